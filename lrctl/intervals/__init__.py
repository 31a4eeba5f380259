"""Interval arithmetic and branch and bound: suprema over the proof's domain, proven.

A sampled supremum is a lower estimate of the true one. The constants of the proof that are
suprema over the domain (``sup u1^c``, ``inf u1^c``, ``sup |beta^c|``, the Lipschitz
constant ell of (14), the attitude allocation's K_c, the command filter's ``sup |beta^c'|``,
``sup |beta^c''|`` and the three parts of ``beta^c'''``) are bounded here from above by interval arithmetic, and the bound is
refined by branch and bound over the few variables each one depends on. The reference time
is one of those variables: the bound covers every ``t`` in ``[0, t_final]``, not the points
of a grid.

Modules
-------
arithmetic
    :class:`Interval`, its outward-rounded primitives, :func:`intersect`, the mean-value
    enclosure :func:`centred`, :func:`partial`, the mean-value enclosure of a partial
    derivative :func:`centred_partial`, and :func:`floored` (an enclosure raised to a proven
    floor).
dual
    :class:`Dual`: first-order forward differentiation with levels (a derivative of a
    computation that itself differentiates).
branch_and_bound
    :func:`maximize` and its result :class:`Maximum`; :func:`ball_contract`, which shrinks
    boxes to their part in unit balls.
allocation
    :func:`polar_allocation`: the allocation (6) in the platform's frame, the same numbers
    as :func:`lrctl.control.allocate` with much narrower enclosures.
reference
    :class:`IntervalReference`: the reference and its derivatives over intervals of time.
domain
    :class:`ProofDomain` and :class:`CommandSpace`, the variables of the allocation over it.
constants
    The functions whose suprema are the constants (:func:`thrust`, :func:`thrust_floor`,
    :func:`vertical_thrust`, :func:`attitude`, :func:`attitude_direction`,
    :func:`direction_factor`) and the analytic :func:`allocation_gain`.
carrier
    :class:`CarrierSpace` and :class:`IntervalLoop`: the carrier command's second and third
    derivatives along the state-feedback loop over boxes of ``(t, e, beta~)``.
jerk_residual
    :func:`jerk_residual_bound`: the residual of the carrier jerk's linear part in beta~.
command_rate
    :class:`RateSpace`: the carrier command's rate ``beta^c'`` over boxes of ``(t, e,
    beta~1)``, in coordinates where the allocation reads four of the six errors.
cache
    The cache of proven results: :func:`cache_dir`, :func:`proof_inputs` (what the cached
    computations run on), :func:`inputs_key` and :func:`cached`.
bounds
    :func:`proven_bounds`, :func:`compute_bounds`, :func:`carrier_bounds`, :class:`Bounds`,
    :class:`Bound`, :func:`proven_jerk_residual` (the jerk residual, cached),
    :func:`command_rate_bound` and :func:`proven_command_rate` (``sup |beta^c'|``, cached).
tight_thrust
    :func:`thrust_floor_bound`, :func:`proven_thrust_floor`, :func:`thrust_sup_bound` and
    :func:`proven_thrust_sup`: ``inf u1^c`` and ``sup u1^c`` to a tight tolerance, for the
    command filter's couplings (cached).
"""

from .arithmetic import (HALF_PI, LIBM_ABS_ERROR, Interval, centred, centred_partial, floored,
                         intersect, partial)
from .bounds import (CARRIER_EVALUATIONS, MAX_EVALUATIONS, RATE_EVALUATIONS, RTOL,
                     VERIFY_EVALUATIONS, Bound, Bounds, carrier_bounds, command_rate_bound,
                     compute_bounds, proven_bounds, proven_command_rate, proven_jerk_residual)
from .command_rate import RATE_VARIABLES, RateSpace
from .tight_thrust import (FLOOR_TIGHT_EVALUATIONS, FLOOR_TIGHT_RTOL, SUP_TIGHT_EVALUATIONS, proven_thrust_floor,
                           proven_thrust_sup, thrust_floor_bound, thrust_sup_bound)
from .cache import cache_dir, cached, inputs_key, proof_inputs
from .allocation import polar_allocation, polar_parts
from .branch_and_bound import Maximum, ball_contract, maximize
from .carrier import CARRIER_VARIABLES, CarrierSpace, IntervalLoop
from .constants import (allocation_gain, attitude, attitude_direction, direction_factor, thrust,
                        thrust_enclosure, thrust_floor, vertical_thrust)
from .domain import COMMAND_VARIABLES, CommandSpace, ProofDomain
from .dual import CENTRE, FLOW, MEAN_VALUE, Dual
from .jerk_residual import jerk_residual_bound
from .reference import TIME_PIECE, IntervalReference

__all__ = [
    "Interval", "LIBM_ABS_ERROR", "HALF_PI", "intersect", "floored", "centred", "centred_partial",
    "partial", "Dual", "CENTRE", "MEAN_VALUE", "FLOW",
    "Maximum", "maximize", "ball_contract", "polar_allocation", "polar_parts",
    "TIME_PIECE", "IntervalReference",
    "ProofDomain", "COMMAND_VARIABLES", "CommandSpace",
    "thrust", "thrust_floor", "thrust_enclosure", "vertical_thrust", "attitude",
    "attitude_direction", "direction_factor", "allocation_gain",
    "CARRIER_VARIABLES", "CarrierSpace", "IntervalLoop", "jerk_residual_bound",
    "RATE_VARIABLES", "RateSpace", "RATE_EVALUATIONS", "command_rate_bound", "proven_command_rate",
    "FLOOR_TIGHT_EVALUATIONS", "FLOOR_TIGHT_RTOL", "SUP_TIGHT_EVALUATIONS", "thrust_floor_bound",
    "proven_thrust_floor", "thrust_sup_bound", "proven_thrust_sup",
    "MAX_EVALUATIONS", "RTOL", "VERIFY_EVALUATIONS", "CARRIER_EVALUATIONS", "Bound", "Bounds",
    "compute_bounds", "carrier_bounds", "cache_dir", "proven_bounds", "proven_jerk_residual",
    "proof_inputs", "inputs_key", "cached",
]
