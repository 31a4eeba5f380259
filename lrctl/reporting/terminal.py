"""``lrctl verify``'s terminal table: the checks, the eps* bracket and the caveats.

Everything fits in :data:`WIDTH` columns (or the terminal's width, when that is narrower and
at least :data:`MIN_WIDTH`): a cell that is too long is wrapped onto continuation lines of
its own column, the paper reference and the method are abbreviated (their full text, like
every other detail, is in ``lrctl verify --json``). Check names are printed exactly as
``--json`` spells them, so a failed check can be looked up by name.
"""

from __future__ import annotations

import re
import shutil
import sys
import textwrap

#: The widest the table gets, in columns.
WIDTH = 100
#: Narrower terminals than this get the :data:`WIDTH` layout anyway (and wrap it).
MIN_WIDTH = 72
#: Columns: header, alignment, and the widest a cell gets before it wraps (None: the rest).
COLUMNS = (("check", "<", None), ("paper", "<", 11), ("value", ">", 10), ("threshold", ">", 10),
           ("method", "<", 8), ("result", "<", 6))
GAP = "  "
_REFERENCE_ABBREVIATIONS = (("Theorem", "Thm"), ("Remark", "Rem"), ("Assumption", "Assum."),
                            (" / ", "/"))


def table_width(stream=None) -> int:
    """:data:`WIDTH`, or the terminal's width when ``stream`` is a narrower terminal."""
    stream = stream or sys.stdout
    if not (hasattr(stream, "isatty") and stream.isatty()):
        return WIDTH
    columns = shutil.get_terminal_size((WIDTH, 24)).columns
    return max(MIN_WIDTH, min(WIDTH, columns))


def number(v) -> str:
    """A value or threshold in at most 10 characters (``n/a`` when it is missing)."""
    if v is None:
        return "n/a"
    if isinstance(v, float) and (v == 0.0 or 1e-3 <= abs(v) < 1e5):
        return f"{v:.4g}"
    return f"{v:.3e}"


def short_reference(reference: str) -> str:
    """``"Theorem 1 / Remark 1"`` -> ``"Thm 1/Rem 1"``; ``"§III-C (peaking)"`` -> ``"§III-C"``."""
    text = re.sub(r"\s*\(.*?\)$", "", reference) if reference.startswith("§") else reference
    for long, short in _REFERENCE_ABBREVIATIONS:
        text = text.replace(long, short)
    return text


def short_method(method: str) -> str:
    """The method without its parenthesis: ``"sampled (20000 points)"`` -> ``"sampled"``."""
    word = method.split(" (")[0]
    return "sim." if word == "simulation" else word


def sampled_line(sampled) -> str:
    """The verdict's provenance in one line: which sampled numbers it uses, if any."""
    if not sampled:
        return ("sampled constants in the verdict: none (each is analytic, interval-proven, an "
                "LMI's or simulated)")
    return (f"sampled constants in the verdict ({len(sampled)}; lower estimates, not proven): "
            + ", ".join(sampled))


def _grid(header, rows, width: int) -> list[str]:
    """Rows of cells laid out in columns, long cells wrapped within their column."""
    caps = [cap for _, _, cap in COLUMNS]
    natural = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    widths = [n if cap is None else min(n, cap) for n, cap in zip(natural, caps)]
    free = caps.index(None)
    others = sum(w for i, w in enumerate(widths) if i != free) + len(GAP) * (len(widths) - 1)
    widths[free] = max(12, min(natural[free], width - others))
    out = []
    for row in [header, *rows]:
        cells = [textwrap.wrap(cell, w, break_on_hyphens=False) or [""] for cell, w in zip(row, widths)]
        for k in range(max(len(c) for c in cells)):
            parts = []
            for (_, align, _), cell, w in zip(COLUMNS, cells, widths):
                text = cell[k] if k < len(cell) else ""
                parts.append(text.rjust(w) if align == ">" else text.ljust(w))
            out.append(GAP.join(parts).rstrip())
        if row is header:
            out.append(GAP.join("-" * w for w in widths))
    return out


def _joint_lines(result, para) -> list:
    """The joint (e, beta~) certificate's line, when it certifies a larger delta."""
    if not result.joint_certifies_larger_delta:
        return []
    j = result.joint
    used = "joint" if result.tight.name == "joint" else "cascade (tight)"
    return para(f"joint (e, beta~) certificate: delta_max = {number(j.delta_max.value)} "
                f"(cascade {number(result.cascade_delta_max.value)}); at delta "
                f"{'converged' if j.fixed_point.converged else 'diverged'}, sup |e1| = "
                f"{number(j.e_extent[0])}, sup |e2| = {number(j.e_extent[1])}; "
                f"the chain uses the {used} domain")


def _lag_lines(result, para) -> list:
    """The eps-scaled filter's lag bound (part of its certificate), when it has one."""
    lag = result.tight.carrier_lag
    if lag is None:
        return []
    return para(f"command filter at w = {number(lag.ratio)}/eps: |beta_f - beta^c| <= "
                f"{number(lag.initial)} + {number(lag.lag)} (lag) + {number(lag.nu)} (nu) = "
                f"{number(lag.total)} {'<=' if lag.holds else '>'} delta - delta_b = "
                f"{number(lag.room)} rad along the loop at eps = {number(lag.eps_bar)}")


def render_table(result, width: int = WIDTH) -> str:
    """The checks, the eps* bracket against the configured eps, and the caveats, as text.

    Parameters
    ----------
    result : lrctl.stability.certificate.Certificate
    width : int, optional
        Columns the text may use; no line is longer.
    """
    header = tuple(name for name, _, _ in COLUMNS)
    rows = [(c.name, short_reference(c.reference), number(c.value), number(c.threshold),
             short_method(c.method), "PASS" if c.passed else "FAIL") for c in result.checks]

    def para(text, indent=""):
        return textwrap.wrap(text, width, initial_indent=indent, subsequent_indent=indent + "  ",
                             break_on_hyphens=False)

    lmi, khalil = result.plant.lmi, result.plant.khalil
    emp = result.empirical
    empirical = "not run" if emp is None else (
        number(emp.eps_star) if emp.eps_star is not None else f"> {number(max(r.eps for r in emp.runs))}")
    largest = "" if emp is None else f" (largest eps inside Omega: {number(emp.largest_inside)})"
    rest = "" if emp is None or emp.rest is None else (
        f"; loop at rest: {emp.rest.reason}" if emp.rest.applies else "; no rest-point check")
    passed = len(result.checks) - len(result.failed)
    lines = [
        *para(f"lrctl verify: scenario {result.scenario.name!r}, delta = {number(result.delta)} rad, "
              f"eps = {number(result.eps)} s"),
        *para(f"Omega: c_e = {number(result.omega.c_e)}, c_beta = {number(result.omega.c_beta)}, "
              f"ell = {number(result.omega.lipschitz)} ({result.omega.domain_source}); "
              f"delta_max = {number(result.omega.delta_max.value)}"),
        *_joint_lines(result, para),
        "",
        *_grid(header, rows, width),
        "",
        *para(f"eps* bracket: Khalil {number(khalil.eps_star)} <= LMI {number(lmi.eps_star)}"
              f"{' (capped)' if lmi.capped else ''} <= empirical {empirical}{largest}{rest}"),
        *(para("empirical runs held to Omega: " + "; ".join(f"{f.label}: {f.formula}" for f in emp.held))
          if emp is not None else []),
        *(para(f"cross-term LMI: (0, {number(lmi.extension.a)}] block-diagonal, "
                + ", ".join(f"[{number(p.a)}, {number(p.b)}]" for p in (lmi.extension, *lmi.chain))
                + f" each with its own x-eta cross term "
                  f"({sum(p.solves for p in (lmi.extension, *lmi.chain))} solves)")
          if lmi.extension is not None else []),
        *_lag_lines(result, para),
        *para(f"configured eps = {number(result.eps)}: "
              + ("inside the certified interval" if lmi.feasible and result.eps <= lmi.eps_star
                 else "NOT certified")),
        f"{passed} of {len(result.checks)} checks passed: " + ("PASS" if result.passed else "FAIL"),
        *para(sampled_line(result.sampled_in_verdict)),
    ]
    if result.failed:
        lines.append(f"failed ({len(result.failed)}):")
        for c in result.failed:
            required = c.cause.get("required") if c.id.startswith("saturation_") else None
            lines += para(c.name, "  - ")
            if required is not None:  # the level the proof needs, in one sentence
                lines += textwrap.wrap(c.note.split("; ")[0], width, initial_indent="      ",
                                       subsequent_indent="      ", break_on_hyphens=False)
    if result.caveats:
        lines += ["", *para(f"CAVEATS ({len(result.caveats)}): what this certificate does not cover. "
                            "They are not checks (no scenario can pass them) and do not enter "
                            "PASS/FAIL; full text in --json.")]
        for i, c in enumerate(result.caveats, start=1):
            lines += para(f"[{i}] {c.name} ({c.reference})", "  ")
            lines += textwrap.wrap(c.detail, width, initial_indent="      ",
                                   subsequent_indent="      ", break_on_hyphens=False)
    return "\n".join(lines)
