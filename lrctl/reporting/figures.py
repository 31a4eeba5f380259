"""Figures that only the report draws, and the SVG that goes inline into its HTML.

The figures of a single run (the paper's Fig. 2 and the estimation errors) come from
:mod:`lrctl.plots`, which also fixes the palette and the rcParams that make the SVG
deterministic; this module adds the eps* bracket of the summary, the reference and
disturbances, the factors of Omega along the runs, the eps sweep, the observer poles and a sketch of the
system. Every function takes numbers that :mod:`lrctl.reporting.build` computed and returns a
matplotlib figure; :func:`inline_svg` turns one into an SVG fragment for the HTML.

A mark that a caption names (an eps* value, say) is drawn as an artist with the SVG id
``mark-<name>`` (:func:`marked`), whatever its value: an eps* of 0 cannot sit on a log axis,
so it is drawn as a labelled marker on the axis's left edge. The tests check that every
mark a caption names is in its figure.
"""

from __future__ import annotations

import re

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import FancyArrowPatch

from ..held_set import factor_values
from ..plots import CHANNEL_COLOURS, PALETTE, decimated, decimation, figure_svg, plt
from ..reference import disturbance_derivatives

_METADATA = re.compile(r"\s*<metadata>.*?</metadata>", re.DOTALL)
_ID = re.compile(r'\bid="([^"]+)"')
_REF = re.compile(r'(href="#|url\(#)([^")]+)')

#: Colour, marker and label of the eps* values and the configured eps, in every figure.
EPS_MARKS = {
    "khalil": (PALETTE[1], "v", r"$\varepsilon^*_{\mathrm{Khalil}}$"),
    "lmi": (PALETTE[2], "s", r"$\varepsilon^*_{\mathrm{LMI}}$"),
    "empirical": (PALETTE[3], "D", r"$\varepsilon^*_{\mathrm{empirical}}$"),
    "eps": (PALETTE[7], "o", r"configured $\varepsilon$"),
}


def marked(artist, name: str):
    """Give ``artist`` the SVG id ``mark-<name>`` (what the captions' marks are checked against)."""
    artist.set_gid(f"mark-{name}")
    return artist


def _value_text(value: float) -> str:
    return "0" if value == 0 else f"{value:.3g} s"


def inline_svg(fig, prefix: str) -> str:
    """The figure as an SVG fragment for inlining into HTML; closes the figure.

    The RDF metadata is dropped (it names external vocabularies), and every ``id`` and
    every reference to one (``href="#..."``, ``url(#...)``) gets ``prefix`` so that
    several figures can share one document without their ids colliding.
    """
    svg = _METADATA.sub("", figure_svg(fig))
    svg = _ID.sub(lambda m: f'id="{prefix}-{m.group(1)}"', svg)
    return _REF.sub(lambda m: f"{m.group(1)}{prefix}-{m.group(2)}", svg)


# --------------------------------------------------------------------------- summary


def bracket_figure(eps_star, eps: float, grid, runs=None):
    """The eps* bracket on a number line (log eps): what is certified, where eps sits.

    Parameters
    ----------
    eps_star : EpsStar
        :attr:`lrctl.Certificate.eps_star`: ``khalil``, ``lmi`` [s] (0 when nothing is
        certified) and ``empirical`` [s] (None when not run or when every run of the grid
        stayed inside Omega).
    eps : float
        The configured eps [s].
    grid : sequence of float
        The eps grid of the empirical bracket (sets the span of the line).
    runs : sequence of EmpiricalRun, optional
        verify's empirical runs (``eps``, ``inside``): drawn as filled (inside Omega) and
        open (left it or diverged) dots.
    """
    values = [v for v in (*grid, eps, eps_star.khalil, eps_star.lmi, eps_star.empirical) if v]
    lo, hi = min(values) / 4.0, max(values) * 4.0
    fig, ax = plt.subplots(figsize=(6.4, 1.9))
    ax.set_xscale("log")
    ax.set_xlim(lo, hi)
    ax.set_ylim(-1.0, 1.6)
    ax.axhline(0.0, color="0.2", lw=1.0)
    ax.grid(False)
    ax.set_yticks([])
    for side in ("left", "right", "top"):
        ax.spines[side].set_visible(False)
    ax.set_xlabel(r"observer parameter $\varepsilon$ [s]")
    lmi = eps_star.lmi or 0.0
    if lmi > 0:
        ax.axvspan(lo, lmi, ymin=0.28, ymax=0.5, color=PALETTE[2], alpha=0.25, lw=0)
        ax.text(np.sqrt(lo * lmi), 0.22, "certified", ha="center", va="bottom", fontsize=7, color="0.2")
    if runs:
        inside = [r.eps for r in runs if r.inside]
        outside = [r.eps for r in runs if not r.inside]
        ax.plot(inside, [-0.45] * len(inside), "o", ms=4, color="0.35", label="simulated: stays in Ω")
        ax.plot(outside, [-0.45] * len(outside), "o", ms=4, mfc="white", color="0.35",
                label="simulated: leaves Ω")
        ax.text(lo * 1.05, -0.45, "grid runs", fontsize=7, va="center", color="0.35")
    heights = {"khalil": 1.3, "lmi": 0.95, "empirical": 1.3, "eps": 0.6}
    zeros = [name for name in ("khalil", "lmi") if getattr(eps_star, name) == 0]
    for name in ("khalil", "lmi", "empirical", "eps"):
        colour, marker, label = EPS_MARKS[name]
        value = eps if name == "eps" else getattr(eps_star, name)
        y = heights[name]
        if value is None:
            if name == "empirical" and runs:  # every run stayed inside: the bracket is open
                marked(ax.add_patch(FancyArrowPatch((max(grid), 0.0), (hi, 0.0), arrowstyle="-|>",
                                                    mutation_scale=14, color=colour, lw=1.8)), name)
                ax.text(max(grid), y, f"{label} > {max(grid):.3g} s", color=colour, fontsize=8, ha="center")
            continue
        x, y0 = (value, 0.0) if value > 0 else (lo, 0.3 * zeros.index(name))
        marked(ax.plot([x], [y0], marker, ms=8, color=colour, clip_on=False, zorder=4)[0], name)
        ax.plot([x, x], [y0, y - 0.08], color=colour, lw=0.8, clip_on=False)
        text = f"{label} = {_value_text(value)}" + (" (none certified)" if value == 0 else "")
        ax.text(x, y, text, color=colour, fontsize=8, ha="left" if value == 0 else "center", va="bottom")
    fig.subplots_adjust(left=0.04, right=0.96, top=0.97, bottom=0.3)
    return fig


# --------------------------------------------------------------------------- scenario


def reference_figure(result):
    """The reference pose q^d(t) and the disturbances sigma_q, sigma_beta of a run.

    Curves that coincide (x^d, y^d and alpha^d of the paper's manoeuvre do, in their own
    units) are told apart by line style and width, so every one stays visible.
    """
    t, s = decimated(result)
    terms = result.scenario.disturbance.as_array()
    sigma = np.array([disturbance_derivatives(float(ti), terms, 0)[0] for ti in t]).reshape(-1, 4)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6.4, 4.4), sharex=True)
    styles = (("-", 2.6), ("--", 1.6), (":", 1.6))
    for (name, label), (ls, lw) in zip((("x_d", "$x^d$ [m]"), ("y_d", "$y^d$ [m]"),
                                        ("alpha_d", r"$\alpha^d$ [rad]")), styles):
        colour = CHANNEL_COLOURS[name[:-2]]
        top.plot(t, s[name], ls=ls, lw=lw, color=colour, label=label)
    top.set_ylabel("reference $q^d$")
    top.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0)
    labels = (r"$\sigma_x$ [m/s$^2$]", r"$\sigma_y$ [m/s$^2$]",
              r"$\sigma_\alpha$ [rad/s$^2$]", r"$\sigma_\beta$ [rad/s$^2$]")
    for j, (label, channel) in enumerate(zip(labels, CHANNEL_COLOURS)):
        bottom.plot(t, sigma[:, j], lw=1.0, color=CHANNEL_COLOURS[channel], label=label)
    if not np.any(sigma):
        bottom.text(0.5, 0.5, "no disturbance in this scenario", transform=bottom.transAxes,
                    ha="center", va="center", fontsize=8)
    bottom.set_ylabel("disturbance")
    bottom.set_xlabel("t [s]")
    bottom.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0)
    fig.subplots_adjust(left=0.11, right=0.76, top=0.97, bottom=0.11, hspace=0.1)
    return fig


# --------------------------------------------------------------------------- runs


#: The y label of each factor of Omega the certificate may have (:mod:`lrctl.held_set`).
FACTOR_LABELS = {"Omega_e": r"$\Omega_e$", "Omega_beta": r"$\Omega_\beta$", "Omega_z1": r"$\Omega_{z_1}$",
                 "Omega_z2": r"$\Omega_{z_2}$", "filter_room": r"$|\beta_f - \beta^c|$ room"}


def omega_figure(results, held):
    """Each factor of Omega along the runs, ``v(t)^T W v(t) / level`` on a log axis; 1 is
    its boundary (:mod:`lrctl.held_set`).

    Parameters
    ----------
    results : dict of label -> Simulation
        Runs to compare (e.g. ``{"ehgo": ..., "nominal": ...}``); the first is drawn solid. A
        run that does not log a factor's coordinates (the nominal loop has no command filter)
        is left out of that panel.
    held : tuple of HeldFactor
        The certificate's Omega (:attr:`lrctl.stability.certificate.Certificate.held`).
    """
    fig, axes = plt.subplots(len(held), 1, figsize=(6.4, 1.2 + 1.7 * len(held)), sharex=True, squeeze=False)
    for ax, factor in zip(axes[:, 0], held):
        drawn = []
        for k, (name, result) in enumerate(results.items()):
            try:
                ratio = factor_values(result, factor) / factor.level
            except ValueError:
                continue
            every = decimation(result.t.size)
            ax.plot(result.t[every], ratio[every], lw=1.0, ls="-" if k == 0 else "--", label=name)
            drawn.append(ratio)
        ax.axhline(1.0, color="k", lw=1.0, ls=":", label=r"boundary of $\Omega$")
        ax.set_yscale("log")
        ax.set_ylim(*_log_limits(np.concatenate(drawn) if drawn else np.ones(1)))
        ax.set_ylabel(FACTOR_LABELS.get(factor.label, factor.label), fontsize=8)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0)
    axes[-1, 0].set_xlabel("t [s]")
    fig.subplots_adjust(left=0.11, right=0.78, top=0.97, bottom=0.1, hspace=0.1)
    return fig


def _log_limits(values, decades: float = 10.0) -> tuple[float, float]:
    """Log-axis limits that show the positive ``values`` and 1, over at most ``decades``."""
    positive = values[np.isfinite(values) & (values > 0)]
    top = max(float(positive.max()) if positive.size else 1.0, 1.0) * 3.0
    bottom = float(positive.min()) if positive.size else top * 1e-3
    return max(bottom / 3.0, top * 10.0 ** -decades), top


def eps_sweep_figure(sweep, fit, eps_star, eps: float):
    """Post-settle max tracking error against eps on log-log axes.

    Parameters
    ----------
    sweep : list of dict
        One row per eps: ``eps``, ``ok`` and ``errors`` (channel -> post-settle max, or
        None for a run that diverged).
    fit : dict or None
        ``{"slope", "intercept", "eps": [...]}`` of the least-squares line through
        ``log err_x`` against ``log eps``, drawn thin and under the data over the eps it
        was fitted on.
    eps_star : EpsStar
        ``khalil``, ``lmi``, ``empirical`` [s]: each drawn (see :func:`marked`) when it is a
        number, a 0 as a labelled marker on the left edge of the axis.
    eps : float
        The scenario's eps [s], marked too.
    """
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    ok = [r for r in sweep if r["ok"]]
    units = {"x": "m", "y": "m", "alpha": "rad", "beta": "rad"}
    symbols = {"x": "$x_P$", "y": "$y_P$", "alpha": r"$\alpha$", "beta": r"$\beta$"}
    markers = {"x": "o", "y": "s", "alpha": "^", "beta": "D"}
    for channel, colour in CHANNEL_COLOURS.items():
        ax.plot([r["eps"] for r in ok], [r["errors"][channel] for r in ok], marker=markers[channel],
                ms=4.5, lw=1.0, color=colour, zorder=3,
                label=f"max |{symbols[channel]} error| [{units[channel]}]")
    for r in sweep:
        if not r["ok"]:
            ax.axvline(r["eps"], color="0.5", lw=0.8, ls="-.")
            ax.annotate("diverged", (r["eps"], 0.5), xycoords=("data", "axes fraction"),
                        rotation=90, fontsize=7, ha="right", va="center")
    if fit is not None:  # fitted on the small-eps runs, drawn over the whole grid
        xs = np.array([min(r["eps"] for r in sweep), max(r["eps"] for r in sweep)])
        ax.plot(xs, np.exp(fit["intercept"]) * xs ** fit["slope"], color="0.3", ls="--",
                lw=0.9, zorder=2, label=f"least-squares fit on $x_P$: slope {fit['slope']:.3f}")
    values = [r["eps"] for r in sweep] + [eps]
    lo = min(values) / 2.0
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(lo, max(values) * 2.0)
    for k, name in enumerate(("khalil", "lmi", "empirical")):
        value = getattr(eps_star, name)
        colour, marker, label = EPS_MARKS[name]
        if value is None:
            continue
        if value > 0:
            marked(ax.axvline(value, color=colour, lw=1.4, label=f"{label} = {value:.3g} s"), name)
        else:
            marked(ax.plot([0.0], [0.06 + 0.07 * k], marker, ms=8, color=colour, clip_on=False, zorder=5,
                           transform=ax.transAxes, label=f"{label} = 0 (none certified; on the axis)")[0], name)
    colour, _, label = EPS_MARKS["eps"]
    marked(ax.axvline(eps, color=colour, lw=1.0, ls=":", label=f"{label} = {eps:.3g} s"), "eps")
    ax.set_xlabel(r"$\varepsilon$ [s]")
    ax.set_ylabel("max error after the settle time")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), fontsize=7, ncol=2)
    fig.subplots_adjust(left=0.12, right=0.97, top=0.97, bottom=0.34)
    return fig


def poles_figure(scenario, eps_values):
    """Observer poles ``p_i / eps`` against the poles of A_e and A_beta.

    When every pole is real (the default), they are drawn on the real axis, as magnitudes
    on a log scale with one row per set, which is what the complex plane would show with an
    empty imaginary axis; otherwise in the complex plane.
    """
    poles = np.asarray(scenario.observer.poles, dtype=complex)
    eps0 = scenario.observer.eps
    eps_all = sorted(set(eps_values) | {eps0})
    loops = ((r"$A_e$ (platform loop)", np.linalg.eigvals(scenario.gains.platform_matrix()), PALETTE[1]),
             (r"$A_\beta$ (carrier loop)", np.linalg.eigvals(scenario.gains.carrier_matrix()), PALETTE[4]))
    every = np.concatenate([poles / e for e in eps_all] + [eig for _, eig, _ in loops])
    if np.all(np.abs(every.imag) <= 1e-9 * np.abs(every).max()):
        return _real_poles(poles.real, eps0, eps_all, loops)
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for e in eps_all:
        p = poles / e
        big = e == eps0
        ax.plot(p.real, p.imag, "o", ms=8 if big else 3, color=PALETTE[0] if big else "0.6",
                mfc=None if big else "none", label=rf"observer, $\varepsilon$ = {e:g} s" if big else None)
    for label, eig, colour in loops:
        ax.plot(eig.real, eig.imag, "s", ms=7, mfc="none", color=colour, label=label)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xscale("symlog", linthresh=1.0)
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_xlabel("Re [1/s]")
    ax.set_ylabel("Im [1/s]")
    ax.legend(loc="lower left", fontsize=7)
    fig.tight_layout()
    return fig


def _real_poles(normalized, eps0, eps_all, loops):
    rows = [(rf"observer, $\varepsilon$ = {e:g} s", -normalized / e, PALETTE[0] if e == eps0 else "0.55",
             e == eps0) for e in eps_all]
    rows += [(label, -eig.real, colour, True) for label, eig, colour in loops]
    fig, ax = plt.subplots(figsize=(6.4, 0.9 + 0.27 * len(rows)))
    for k, (label, mags, colour, strong) in enumerate(rows):
        values, counts = np.unique(np.round(mags, 9), return_counts=True)
        ax.plot(values, [k] * len(values), "o" if k < len(eps_all) else "s", color=colour,
                ms=7 if strong else 4, mfc=colour if strong else "none")
        for v, n in zip(values, counts):
            if n > 1 and strong:
                ax.annotate(f"×{n}", (v, k), textcoords="offset points", xytext=(7, -3), fontsize=7)
    ax.set_yticks(range(len(rows)))
    ax.set_yticklabels([label for label, *_ in rows], fontsize=7)
    ax.set_ylim(-0.7, len(rows) - 0.3)
    ax.invert_yaxis()
    ax.set_xscale("log")
    ax.set_xlabel("|pole| = −Re(pole) [1/s] (every pole is real and negative)")
    fig.tight_layout()
    return fig


def sketch_figure(result, instants):
    """The system at a few instants: carrier, rod, platform and both thrusts.

    Thrust arrows have length ``L u / (m g)`` (a thrust equal to the total weight is one rod
    length); the dashed curve is the desired platform path. The limits contain every arrow.
    """
    s = result.series
    plant = result.scenario.plant
    L, weight = plant.L, plant.m * plant.g
    fig, axes = plt.subplots(1, len(instants), figsize=(1.5 * len(instants) + 0.5, 3.6),
                             sharex=True, sharey=True)
    xs, ys = [np.asarray(s["x_d"]), ], [np.asarray(s["y_d"])]
    carrier, platform = PALETTE[0], PALETTE[1]
    for ax, t in zip(np.atleast_1d(axes), instants):
        i = min(int(np.searchsorted(result.t, t)), result.t.size - 1)
        xp, yp, al, be = (float(s[k][i]) for k in ("x", "y", "alpha", "beta"))
        xq, yq = xp - L * np.sin(al), yp + L * np.cos(al)
        ax.plot(s["x_d"], s["y_d"], "--", color="0.65", lw=0.8)
        ax.plot([xp, xq], [yp, yq], color="0.3", lw=1.5)
        _bar(ax, xq, yq, be, 0.30 * L, carrier)
        _bar(ax, xp, yp, al, 0.15 * L, platform)
        for (x0, y0, angle, u, colour) in ((xq, yq, be + np.pi / 2, s["u1"][i], carrier),
                                           (xp, yp, al, s["u3"][i], platform)):
            n = L * float(u) / weight
            tip = (x0 + n * np.cos(angle), y0 + n * np.sin(angle))
            ax.add_patch(FancyArrowPatch((x0, y0), tip, arrowstyle="-|>", mutation_scale=11,
                                         color=colour, lw=1.6, zorder=4))
            xs.append(np.array([x0, tip[0]]))
            ys.append(np.array([y0, tip[1]]))
        ax.set_title(f"t = {result.t[i]:.3g} s", fontsize=8)
        ax.set_xlabel("x [m]")
        xs.append(np.array([xq, xp]))
        ys.append(np.array([yq, yp]))
    allx, ally = np.concatenate(xs), np.concatenate(ys)
    pad = 0.25 * L
    first = np.atleast_1d(axes)[0]
    first.set_xlim(allx.min() - pad, allx.max() + pad)
    first.set_ylim(ally.min() - pad, ally.max() + pad)
    for ax in np.atleast_1d(axes):
        ax.set_aspect("equal", adjustable="box")
    first.set_ylabel("y [m]")
    handles = [Line2D([], [], color=carrier, lw=3, label="carrier, thrust $u_1$ (arrow)"),
               Line2D([], [], color=platform, lw=3, label="platform, thrust $u_3$ (arrow)"),
               Line2D([], [], color="0.3", lw=1.5, label="rod"),
               Line2D([], [], color="0.65", ls="--", label="desired platform path")]
    fig.legend(handles=handles, loc="lower center", ncol=2, fontsize=7)
    fig.tight_layout(rect=(0, 0.13, 1, 1))
    return fig


def _bar(ax, x, y, angle, half, colour):
    """A rigid body as a bar of half-length ``half`` along ``angle`` with rotor dots."""
    dx, dy = half * np.cos(angle), half * np.sin(angle)
    ax.plot([x - dx, x + dx], [y - dy, y + dy], color=colour, lw=3, solid_capstyle="round")
    ax.plot([x - dx, x + dx], [y - dy, y + dy], "o", color=colour, ms=3)
