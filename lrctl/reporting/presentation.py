"""How the report says things: typeset symbols, SI units, and each check in human words.

:mod:`lrctl.stability` names its checks and explains them in plain ASCII (``beta~1``,
``eps^-1``, ``Omega_e``) because that is what a terminal and ``--json`` need. The report
never splices those strings into its prose. Instead:

- :data:`CHECKS` maps every check of ``lrctl verify`` (by its stable ``id``) to a short human
  title, the relation it tests written in typeset symbols, and the unit of its value;
- :func:`present_checks` turns each check's structured fields (value, threshold, passed,
  and its ``cause``) into a reason in words;
- :func:`typeset` turns whatever ASCII math remains (a caveat's detail, a bound's formula)
  into HTML with Unicode letters, sub- and superscripts, so that the PDF is searchable and
  no ``eps^`` or ``beta~`` reaches the reader;
- :func:`si_unit` writes every unit in one style (``kg·m²``, ``m/s²``, ``s⁻¹``).
"""

from __future__ import annotations

import math
import re
import unicodedata
from dataclasses import dataclass

from markupsafe import Markup, escape

from ..stability.hypotheses import domain_suffix

GREEK = {
    "alpha": "α", "beta": "β", "gamma": "γ", "delta": "δ", "eps": "ε", "epsilon": "ε",
    "zeta": "ζ", "eta": "η", "theta": "θ", "lambda": "λ", "mu": "μ", "nu": "ν", "xi": "ξ",
    "pi": "π", "rho": "ρ", "sigma": "σ", "varsigma": "ς", "tau": "τ", "phi": "φ",
    "chi": "χ", "omega": "ω", "Omega": "Ω", "ell": "ℓ",
}
_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")
_TILDE, _HAT, _BAR = "\u0303", "\u0302", "\u0304"
_PRIMES = {"'": "′", "''": "″", "'''": "‴"}

_NAME = "|".join(sorted(map(re.escape, GREEK), key=len, reverse=True)) + r"|[A-Za-z]+"
_SUB = r"(?:_(?!hat\b|bar\b)(?:[A-Za-z]+|\d+|\([^()]*\)))"
_TOKEN = re.compile(
    rf"(?<![\w.])(?P<base>{_NAME})(?P<tilde>~)?(?P<num>\d+)?(?P<subs>{_SUB}*)"
    r"(?P<hat>-hat|_hat|_bar)?(?P<sup>\^(?:c|T|d|k|i|-?\d+(?:/\d+)?))?(?P<hat2>-hat)?"
    r"(?P<primes>'{1,3})?(?P<star>\*)?(?![\w])")
_NUMBER = re.compile(r"(?<![\w.])(\d+(?:\.\d+)?)e([+-]?\d+)(?![\w.])")
_OPERATORS = ((r"<=", "≤"), (r">=", "≥"), (r"->", "→"), (r"(?<=\s)~(?=\s)", "∼"), (r" - ", " − "),
              (r"(?<=[\s(=\[,])-(?=[\w(|]|$)", "−"))


def _symbol(m: re.Match) -> str:
    base, sub_parts = m["base"], []
    undecorated = not any(m[g] for g in ("tilde", "num", "subs", "hat", "sup", "hat2", "primes", "star"))
    if undecorated and base == "sqrt":
        return "√"
    if undecorated and base not in GREEK:
        return str(escape(base))
    words = [p[1:] for p in re.findall(_SUB, m["subs"] or "")] + [base]
    if base not in GREEK and any(len(w) >= 4 and w.isalpha() and w not in GREEK for w in words):
        # An identifier (a label such as command_jerk_e), not a symbol: as code.
        html = f"<code>{escape(base + (m['num'] or '') + (m['subs'] or ''))}</code>"
    else:
        text = GREEK.get(base, base)
        if m["tilde"]:
            text += _TILDE
        if m["hat"] or m["hat2"]:
            text += _BAR if m["hat"] == "_bar" else _HAT
        if m["num"]:
            sub_parts.append(m["num"])
        for part in re.findall(_SUB, m["subs"] or ""):
            inner = part[1:]
            sub_parts.append(_typeset_text(inner) if inner.startswith("(") else GREEK.get(inner, inner))
        html = str(escape(unicodedata.normalize("NFC", text)))
        if sub_parts:
            html += f"<sub>{','.join(sub_parts)}</sub>"
    if m["sup"]:
        sup = m["sup"][1:]
        html += "ᵀ" if sup == "T" else f"<sup>{sup.replace('-', '−')}</sup>"
    if m["primes"]:
        html += _PRIMES[m["primes"]]
    if m["star"]:
        html += "*"
    return html


def _number(m: re.Match) -> str:
    return fmt(float(f"{m[1]}e{m[2]}"))


def _typeset_text(text: str) -> str:
    text = text.replace("margin x sup", "margin × sup")
    out, last = [], 0
    for m in _TOKEN.finditer(text):
        out.append(_gap(text[last:m.start()]))
        out.append(_symbol(m))
        last = m.end()
    out.append(_gap(text[last:]))
    html = "".join(out)
    html = re.sub(r"\)\^(-?\w+)", lambda m: f")<sup>{m[1].replace('-', '−')}</sup>", html)
    return re.sub(r"\)_(\w+)", lambda m: f")<sub>{m[1]}</sub>", html)


def _gap(text: str) -> str:
    text = _NUMBER.sub(_number, text)
    for pattern, repl in _OPERATORS:
        text = re.sub(pattern, repl, text)
    return str(escape(text))


def typeset(text: str | None) -> Markup:
    """ASCII math in ``text`` as HTML: ``beta~1`` -> β̃₁, ``eps^-1`` -> ε⁻¹, ``<=`` -> ≤.

    Everything else is escaped, so the result is safe to put into the template.
    """
    return Markup(_typeset_text(text or ""))


def fmt(value, unit: str = "", digits: int = 4) -> str:
    """A number with ``digits`` significant digits, powers of ten as ``×10⁻³``, and its unit.

    None (a value the certificate could not compute) prints as "n/a"; the unit is written
    by :func:`si_unit`.
    """
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    text = f"{float(value):.{digits}g}"
    if "e" in text:
        mantissa, exponent = text.split("e")
        power = f"10{str(int(exponent)).translate(_SUPERSCRIPT)}"
        text = f"{mantissa}×{power}"
    text = text.replace("-", "−")
    unit = si_unit(unit)
    return f"{text} {unit}" if unit else text


def fmt_pole(value, digits: int = 4) -> str:
    """A pole: a real one as :func:`fmt` writes a number, a complex one as ``a ± b j``."""
    z = complex(value)
    if z.imag == 0:
        return fmt(z.real, digits=digits)
    return f"{fmt(z.real, digits=digits)} {'+' if z.imag > 0 else '−'} {fmt(abs(z.imag), digits=digits)}j"


_UNIT_POWERS = re.compile(r"\^(-?\d+)")


def si_unit(unit: str) -> str:
    """A unit of the scenario or the certificate in one typeset SI style.

    ``"kg m^2"`` -> ``"kg·m²"``, ``"m/s^2"`` -> ``"m/s²"``, ``"1/s"`` -> ``"s⁻¹"``,
    ``"1/s^2"`` -> ``"s⁻²"``; ``"-"`` and ``""`` (dimensionless) -> ``""``.
    """
    unit = (unit or "").strip()
    if unit in ("-", ""):
        return ""
    parts = [p.strip() for p in unit.split(",")]
    out = []
    for p in parts:
        m = re.fullmatch(r"1/s(?:\^(\d+)|²)?", p)
        if m:
            power = m[1] or ("2" if p.endswith("²") else "1")
            out.append("s" + f"-{power}".translate(_SUPERSCRIPT))
            continue
        p = _UNIT_POWERS.sub(lambda m: m[1].translate(_SUPERSCRIPT), p)
        out.append(re.sub(r"(?<=\w) (?=\w)", "·", p))
    return ", ".join(out)


# --------------------------------------------------------------------------- checks


@dataclass(frozen=True)
class CheckStyle:
    """How the report names one check of ``lrctl verify``.

    ``title`` is plain words; ``statement`` is the relation tested, as HTML; ``unit`` is the
    unit of its value and threshold; ``relation`` is how value and threshold must compare.
    """

    title: str
    statement: str
    unit: str = ""
    relation: str = "≤"


#: The estimate each saturation clips, and the unit of its level.
SATURATED = {
    "e1": ("ê<sub>1</sub>", "m, rad"), "e2": ("ê<sub>2</sub>", "m/s, rad/s"),
    "sigma_q": ("σ̂<sub>q</sub>", "m/s^2, rad/s^2"), "beta1": ("the estimate of β̃<sub>1</sub>", "rad"),
    "beta2": ("the estimate of β̃<sub>2</sub>", "rad/s"), "varsigma_beta": ("the estimate of ς<sub>β</sub>", "rad/s^2"),
}


def _lyapunov_style(matrix: str) -> CheckStyle:
    return CheckStyle("Lyapunov equation solved", f"for A = {typeset(matrix)}: max |P A + Aᵀ P + I| ≤ tolerance")


def _saturation_style(symbol: str, unit: str) -> CheckStyle:
    return CheckStyle(f"Saturation of {symbol} inactive on Ω", f"sup of {symbol} on Ω ≤ its clip level", unit)


#: Every check of ``lrctl verify``, by its ``id`` (:class:`lrctl.stability.hypotheses.Check`).
CHECKS = {
    "a_e_hurwitz": CheckStyle("Platform loop is Hurwitz", "max Re λ(A<sub>e</sub>) &lt; 0", "1/s", "<"),
    "a_beta_hurwitz": CheckStyle("Carrier loop is Hurwitz", "max Re λ(A<sub>β</sub>) &lt; 0", "1/s", "<"),
    "a0_hurwitz": CheckStyle("Observer error dynamics are Hurwitz", "max Re λ(A<sub>0</sub>) &lt; 0", "1/s", "<"),
    "lyapunov_p_e": _lyapunov_style("A_e"),
    "lyapunov_p_beta": _lyapunov_style("A_beta"),
    "fixed_point_converges": CheckStyle(
        "Invariant set is self-consistent",
        "the fixed point of ℓ and c<sub>e</sub> in (16) converges (c<sub>e</sub> stays below the cap)"),
    "delta_below_delta_max": CheckStyle("Attitude margin within reach", "δ ≤ δ<sub>max</sub>", "rad"),
    "thrust_bound_holds": CheckStyle("Thrust bound holds on the samples",
                                     "sampled sup u<sub>1</sub><sup>c</sup> ≤ analytic bound", "N"),
    "lipschitz_bound_holds": CheckStyle("Lipschitz bound holds on the samples",
                                        "sampled ℓ ≤ analytic ℓ of (14)", "1/s^2"),
    "proven_bounds_consistent": CheckStyle(
        "Samples within the proven bounds",
        "every sampled supremum ≤ its interval or analytic bound (the value counts the "
        "exceptions: any is a bug)", "", "="),
    "assumption_2": CheckStyle("Carrier thrust never horizontal", "sup |β<sup>c</sup>| &lt; π/2 − δ", "rad", "<"),
    "thrust_positive": CheckStyle("Carrier thrust stays positive", "inf u<sub>1</sub><sup>c</sup> &gt; 0", "N", ">"),
    "initial_e_inside": CheckStyle("Initial tracking error inside Ω<sub>e</sub>",
                                   "V<sub>e</sub>(0) &lt; c<sub>e</sub>", "", "<"),
    "initial_beta_inside": CheckStyle("Initial attitude error inside Ω<sub>β</sub>",
                                      "V<sub>β</sub>(0) &lt; c<sub>β</sub>", "", "<"),
    "joint_ellipsoid_valid": CheckStyle(
        "Joint invariant ellipsoid re-checked",
        "the S-procedure matrix of the joint (e, β̃) ellipsoid is negative definite (eigvalsh)",
        "", "<"),
    "initial_joint_inside": CheckStyle("Initial state inside the joint set",
                                       "z(0)ᵀ P z(0) / δ² &lt; 1", "", "<"),
    **{f"saturation_{name}": _saturation_style(symbol, unit) for name, (symbol, unit) in SATURATED.items()},
    "lemma1_rate": CheckStyle("Composite Lyapunov function decreases",
                              "V = d V<sub>e</sub> + V<sub>β</sub> has V̇ ≤ −rate·V with rate &gt; 0", "1/s", ">"),
    "initial_estimation_covered": CheckStyle(
        "Initial estimation error covered",
        "every scaled estimation error that grows like ε<sup>−k</sup> at t = 0 (their count is the "
        "value) is covered by the level set (Remark 1)", "", "="),
    "eps_order_khalil_lmi": CheckStyle("Khalil’s bound below the LMI bound",
                                       "ε*<sub>Khalil</sub> ≤ ε*<sub>LMI</sub>", "s"),
    "eps_order_lmi_empirical": CheckStyle("LMI bound below the simulated ε*",
                                          "ε*<sub>LMI</sub> ≤ ε*<sub>empirical</sub>", "s"),
    "eps_certified": CheckStyle("Configured ε is certified", "ε ≤ ε*<sub>LMI</sub>", "s"),
}

_NEGATION = {"<": "is not below", "≤": "exceeds", ">": "is not above", "=": "differs from"}


@dataclass(frozen=True)
class CheckView:
    """One check as the report shows it (every text already HTML)."""

    number: int
    id: str
    name: str
    title: Markup
    statement: Markup
    reference: Markup
    value: str
    threshold: str
    passed: bool
    method: Markup
    reason: Markup
    note: Markup
    one_shot_domain: bool


def present_checks(checks) -> list[CheckView]:
    """Every check (:class:`~lrctl.stability.hypotheses.Check`, in order) with its title,
    relation and reason, numbered from 1."""
    return [_present(i, c) for i, c in enumerate(checks, start=1)]


def _present(number: int, check) -> CheckView:
    style = CHECKS.get(check.id)
    if style is None:  # a check this map does not know yet: typeset its own words
        title = statement = typeset(check.name)
        unit = ""
    else:
        title, statement, unit = Markup(style.title), Markup(style.statement), style.unit
    one_shot = "domain" in check.cause
    note = check.note
    if one_shot:  # the domain is a column mark (†), not words
        note = re.sub(r"\s*" + re.escape(domain_suffix(check.cause["domain"]).strip()) + r"$", "", note)
    reason = _reason(style or CheckStyle(check.name, check.name), check, unit)
    # A failed check with a cause of its own needs no note: the note says the same in ASCII.
    specific = not check.passed and style is not None and not isinstance(reason, _Generic)
    return CheckView(
        number=number, id=check.id, name=check.name, title=title, statement=statement,
        reference=typeset(check.reference), value=fmt(check.value, unit),
        threshold=fmt(check.threshold, unit), passed=check.passed,
        method=typeset(check.method), reason=reason,
        note=Markup("") if specific else typeset(note), one_shot_domain=one_shot)


def _reason(style: CheckStyle, check, unit: str) -> Markup:
    """Why the check passed or failed, in words, from its value, threshold and cause."""
    v, t = fmt(check.value, unit), fmt(check.threshold, unit)
    key, cause = check.id, check.cause
    if check.value is None or check.threshold is None:
        return Markup("not computed: ") + typeset(check.note)
    if check.passed and key.startswith("eps_order_") and not check.value and not check.threshold:
        return Markup("holds trivially: neither bound certifies any ε (both are 0)")
    if check.passed and key == "initial_estimation_covered":
        return Markup("no scaled estimation error peaks at t = 0" if not check.value else
                      f"{escape(v)} component(s) peak at t = 0, and the level set covers what they inject")
    if check.passed:
        return Markup(f"{escape(v)} {style.relation} {escape(t)}")
    if key == "fixed_point_converges":
        n = cause["iterations"]
        return Markup(f"c<sub>e</sub> grows to {escape(v)}, past the cap {escape(t)}, after {n} "
                      f"iteration{'s' if n != 1 else ''}: at δ = {escape(fmt(cause['delta'], 'rad'))} no "
                      "level set Ω<sub>e</sub> contains the errors it has to bound")
    if key == "delta_below_delta_max":
        return Markup(f"δ = {escape(v)} exceeds δ<sub>max</sub> = {escape(t)}, the largest δ for "
                      "which the fixed point converges")
    if key == "assumption_2":
        return Markup(f"sup |β<sup>c</sup>| reaches {escape(v)} &gt; π/2 − δ = {escape(t)}: on Ω the "
                      "commanded carrier attitude can reach (or pass) horizontal thrust")
    if key.startswith("saturation_"):
        return Markup(f"on Ω the true value reaches {escape(v)}, above its clip level {escape(t)}: the "
                      f"proof needs a level of at least {escape(fmt(cause['required'], unit))} "
                      f"(suggested {escape(fmt(cause['suggested'], unit))})")
    if key == "initial_estimation_covered":
        which = ", ".join(str(typeset(p)) for p in cause["peaking"]) or escape(v)
        return Markup(f"at t = 0 the scaled estimation error grows as ε → 0: {which}; V(0) is "
                      "unbounded and no level set can hold it")
    if key == "eps_certified":
        if not cause["lmi_feasible"] or not check.threshold:
            reason = re.sub(r"^not certified( for any eps_bar)?: ", "", cause["lmi_reason"])
            return Markup("no ε is certified: ") + typeset(reason)
        return Markup(f"ε = {escape(v)} exceeds the certified ε*<sub>LMI</sub> = {escape(t)}")
    return _Generic(f"{escape(v)} {_NEGATION.get(style.relation, 'fails against')} {escape(t)}")


class _Generic(Markup):
    """A reason made from the value and threshold alone (the check's note then follows)."""


# --------------------------------------------------------------------------- caveats

#: Caveats of ``lrctl verify`` by name: a title in words.
CAVEATS = (
    (r"comparison system leaves out varsigma_beta_rate",
     "The carrier disturbance ς<sub>β</sub> is not slow under output feedback"),
    (r"comparison system leaves out beta_measurement",
     "The carrier observer is driven by the estimated command β̂<sup>c</sup>"),
    (r"sampled constants are used as bounds", "Some constants are sampled, not proven"),
)


def caveat_title(name: str) -> Markup:
    """The human title of a caveat (its typeset name when the map does not know it)."""
    for pattern, title in CAVEATS:
        if re.fullmatch(pattern, name):
            return Markup(title)
    return typeset(name)
