"""How the report says things: typeset symbols, SI units, and each check in human words.

:mod:`lrctl.stability` names its checks and explains them in plain ASCII (``beta~1``,
``eps^-1``, ``Omega_e``) because that is what a terminal and ``--json`` need. The report
never splices those strings into its prose. Instead:

- :data:`CHECKS` maps every check of ``lrctl verify`` (by its name) to a short human title,
  the relation it tests written in typeset symbols, and the unit of its value;
- :func:`present_checks` turns each check's structured fields (value, threshold, passed,
  and the certificate's own numbers) into a reason in words;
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

    ``title`` is plain words; ``statement`` is the relation tested, as HTML, with
    ``{x}`` replaced by the symbol the check's name captured; ``unit`` is the unit of its
    value and threshold; ``relation`` is how value and threshold must compare.
    """

    pattern: str
    title: str
    statement: str
    unit: str = ""
    relation: str = "≤"


#: Every check of ``lrctl verify``, matched by its name (a regular expression).
CHECKS = (
    CheckStyle(r"A_e Hurwitz", "Platform loop is Hurwitz", "max Re λ(A<sub>e</sub>) &lt; 0", "1/s", "<"),
    CheckStyle(r"A_beta Hurwitz", "Carrier loop is Hurwitz", "max Re λ(A<sub>β</sub>) &lt; 0", "1/s", "<"),
    CheckStyle(r"A0 Hurwitz", "Observer error dynamics are Hurwitz", "max Re λ(A<sub>0</sub>) &lt; 0",
               "1/s", "<"),
    CheckStyle(r"P for (?P<x>A_e|A_beta) solves .*", "Lyapunov equation solved",
               "for A = {x}: max |P A + Aᵀ P + I| ≤ tolerance"),
    CheckStyle(r"fixed point of ell and c_e converges", "Invariant set is self-consistent",
               "the fixed point of ℓ and c<sub>e</sub> in (16) converges (c<sub>e</sub> stays below the cap)"),
    CheckStyle(r"delta <= delta_max", "Attitude margin within reach", "δ ≤ δ<sub>max</sub>", "rad"),
    CheckStyle(r"sampled sup u1\^c <= analytic bound", "Thrust bound holds on the samples",
               "sampled sup u<sub>1</sub><sup>c</sup> ≤ analytic bound", "N"),
    CheckStyle(r"sampled ell <= analytic ell", "Lipschitz bound holds on the samples",
               "sampled ℓ ≤ analytic ℓ of (14)", "1/s^2"),
    CheckStyle(r"sampled values within the proven bounds", "Samples within the proven bounds",
               "every sampled supremum ≤ its interval or analytic bound (the value counts the "
               "exceptions: any is a bug)", "", "="),
    CheckStyle(r"sup \|beta\^c\| < pi/2 - delta", "Carrier thrust never horizontal",
               "sup |β<sup>c</sup>| &lt; π/2 − δ", "rad", "<"),
    CheckStyle(r"inf u1\^c > 0", "Carrier thrust stays positive", "inf u<sub>1</sub><sup>c</sup> &gt; 0",
               "N", ">"),
    CheckStyle(r"initial e in Omega_e", "Initial tracking error inside Ω<sub>e</sub>",
               "V<sub>e</sub>(0) &lt; c<sub>e</sub>", "", "<"),
    CheckStyle(r"initial beta~ in Omega_beta", "Initial attitude error inside Ω<sub>β</sub>",
               "V<sub>β</sub>(0) &lt; c<sub>β</sub>", "", "<"),
    CheckStyle(r"saturation (?P<x>\w+) inactive on the domain", "Saturation of {x} inactive on Ω",
               "sup of {x} on Ω ≤ its clip level"),
    CheckStyle(r"composite V = d V_e \+ V_beta decreases", "Composite Lyapunov function decreases",
               "V = d V<sub>e</sub> + V<sub>β</sub> has V̇ ≤ −rate·V with rate &gt; 0", "1/s", ">"),
    CheckStyle(r"initial estimation error (does not peak|covered)", "Initial estimation error covered",
               "every scaled estimation error that grows like ε<sup>−k</sup> at t = 0 (their count is the "
               "value) is covered by the level set (Remark 1)", "", "="),
    CheckStyle(r"eps\* order: Khalil <= LMI", "Khalil’s bound below the LMI bound",
               "ε*<sub>Khalil</sub> ≤ ε*<sub>LMI</sub>", "s"),
    CheckStyle(r"eps\* order: LMI <= empirical", "LMI bound below the simulated ε*",
               "ε*<sub>LMI</sub> ≤ ε*<sub>empirical</sub>", "s"),
    CheckStyle(r"eps <= certified eps\* \(LMI\)", "Configured ε is certified", "ε ≤ ε*<sub>LMI</sub>", "s"),
)

#: The estimate each saturation clips, and the unit of its level.
SATURATED = {
    "e1": ("ê<sub>1</sub>", "m, rad"), "e2": ("ê<sub>2</sub>", "m/s, rad/s"),
    "sigma_q": ("σ̂<sub>q</sub>", "m/s^2, rad/s^2"), "beta1": ("the estimate of β̃<sub>1</sub>", "rad"),
    "beta2": ("the estimate of β̃<sub>2</sub>", "rad/s"), "varsigma_beta": ("the estimate of ς<sub>β</sub>", "rad/s^2"),
}
_NEGATION = {"<": "is not below", "≤": "exceeds", ">": "is not above", "=": "differs from"}
_DOMAIN_NOTE = re.compile(r"\s*\[domain: [^\]]*\]\s*$")


def check_style(name: str) -> tuple[CheckStyle, dict] | None:
    """The :class:`CheckStyle` whose pattern matches the check ``name``, and its groups."""
    for style in CHECKS:
        m = re.fullmatch(style.pattern, name)
        if m:
            return style, m.groupdict()
    return None


@dataclass(frozen=True)
class CheckView:
    """One check as the report shows it (every text already HTML)."""

    number: int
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


def present_checks(cert: dict) -> list[CheckView]:
    """Every check of the certificate document with its title, relation and reason."""
    return [_present(i, c, cert) for i, c in enumerate(cert["checks"], start=1)]


def _present(number: int, check: dict, cert: dict) -> CheckView:
    found = check_style(check["name"])
    if found is None:  # a check this map does not know yet: typeset its own words
        style, groups = CheckStyle("", check["name"], check["name"]), {}
        title, statement = typeset(check["name"]), typeset(check["name"])
    else:
        style, groups = found
        symbol = {k: _group_symbol(k, v) for k, v in groups.items()}
        title, statement = Markup(style.title.format(**symbol)), Markup(style.statement.format(**symbol))
    unit = style.unit
    if "x" in groups and groups["x"] in SATURATED:
        unit = SATURATED[groups["x"]][1]
    note = check.get("note", "")
    one_shot = bool(_DOMAIN_NOTE.search(note))
    reason = _reason(style, check, cert, unit)
    # A failed check with a cause of its own needs no note: the note says the same in ASCII.
    specific = not check["passed"] and found is not None and not isinstance(reason, _Generic)
    return CheckView(
        number=number, name=check["name"], title=title, statement=statement,
        reference=typeset(check["reference"]), value=fmt(check["value"], unit),
        threshold=fmt(check["threshold"], unit), passed=check["passed"],
        method=typeset(check["method"]), reason=reason,
        note=Markup("") if specific else typeset(_DOMAIN_NOTE.sub("", note)), one_shot_domain=one_shot)


def _group_symbol(key: str, value: str) -> str:
    if value in SATURATED:
        return SATURATED[value][0]
    return str(typeset(value)) if key == "x" else str(escape(value))


def _reason(style: CheckStyle, check: dict, cert: dict, unit: str) -> Markup:
    """Why the check passed or failed, in words, from its value, threshold and the certificate."""
    v, t = fmt(check["value"], unit), fmt(check["threshold"], unit)
    name = check["name"]
    if check["value"] is None or check["threshold"] is None:
        return Markup("not computed: ") + typeset(check.get("note", ""))
    if check["passed"] and name.startswith("eps* order") and not check["value"] and not check["threshold"]:
        return Markup("holds trivially: neither bound certifies any ε (both are 0)")
    if check["passed"] and name.startswith("initial estimation error"):
        return Markup("no scaled estimation error peaks at t = 0" if not check["value"] else
                      f"{escape(v)} component(s) peak at t = 0, and the level set covers what they inject")
    if check["passed"]:
        return Markup(f"{escape(v)} {style.relation} {escape(t)}")
    fp, lmi = cert.get("fixed_point", {}), cert.get("lmi", {})
    if name.startswith("fixed point"):
        n = len(fp.get("history", []))
        return Markup(f"c<sub>e</sub> grows to {escape(v)}, past the cap {escape(t)}, after {n} "
                      f"iteration{'s' if n != 1 else ''}: at δ = {escape(fmt(cert['delta'], 'rad'))} no "
                      "level set Ω<sub>e</sub> contains the errors it has to bound")
    if name.startswith("delta <="):
        return Markup(f"δ = {escape(v)} exceeds δ<sub>max</sub> = {escape(t)}, the largest δ for "
                      "which the fixed point converges")
    if name.startswith("sup |beta^c|"):
        return Markup(f"sup |β<sup>c</sup>| reaches {escape(v)} &gt; π/2 − δ = {escape(t)}: on Ω the "
                      "commanded carrier attitude can reach (or pass) horizontal thrust")
    if name.startswith("saturation"):
        sat = next((s for s in cert.get("saturation", []) if name == f"saturation {s['name']} inactive on the domain"), None)
        suggested = f"; a level of {escape(fmt(sat['suggested'], unit))} would contain it" if sat else ""
        return Markup(f"on Ω the estimate can reach {escape(v)}, above its clip level {escape(t)}{suggested}")
    if name.startswith("initial estimation error"):
        peaking = cert.get("comparison_system", {}).get("initial_condition", {}).get("peaking", [])
        which = ", ".join(str(typeset(p)) for p in peaking) or escape(v)
        return Markup(f"at t = 0 the scaled estimation error grows as ε → 0: {which}; V(0) is "
                      "unbounded and no level set can hold it")
    if name.startswith("eps <= certified"):
        if not lmi.get("feasible", False) or not check["threshold"]:
            reason = re.sub(r"^not certified( for any eps_bar)?: ", "", lmi.get("reason", ""))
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
