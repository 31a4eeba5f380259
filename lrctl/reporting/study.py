"""The study section of the report (``lrctl report --study SPEC``): what a sweep found.

The table is the one ``lrctl sweep SPEC`` writes (:func:`lrctl.sweeping.sweep`, resumed from
its index, so a sweep already run costs nothing here). This module only arranges it:

- the eps trade-off: the post-settle max |x - x^d| against eps (median over the Monte Carlo
  draws, with their range), one curve per value of the other grid axes (noise level,
  f_s, ...), the smallest error of each curve and the certified eps* marked;
- the distribution of that error across the draws, per grid point;
- the probability of leaving Omega per grid point: the share of runs with ``left_omega``
  (each run held to its own certificate's Omega, :mod:`lrctl.sweeping`), a run that did not
  finish counting as having left. Only a study run with ``verify = true`` has that column;
  without it no run has a certificate to be held to, and the section says the probability
  is not computed rather than compare the table's ``V_e_max`` and ``V_beta_max`` (Lyapunov
  levels, in other weights and for a command filter other coordinates than Omega's) with
  the report scenario's ``c_e`` and ``c_beta``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..plots import plt
from ..stability.certificate import Certificate, EpsStar

#: The section's figures, in order (the report numbers them after its own).
FIGURE_IDS = ("fig-study-tradeoff", "fig-study-distribution", "fig-study-omega")
#: The error the section is about: the post-settle max of |x - x^d| (m).
ERROR = "x_max_after_settle"
FINISHED = ("ok", "not tracking")


@dataclasses.dataclass(frozen=True)
class StudyData:
    """A study and its table (one row per run)."""

    study: object
    table: object  # pandas.DataFrame
    path: str


def gather_study(spec, out="sweep-out", *, log=None) -> StudyData:
    """Run (or resume) the sweep of ``spec`` and keep its table."""
    from ..study import load_study
    from ..sweeping import sweep

    study = load_study(spec)
    info: dict = {}
    table = sweep(study, out=out, log=log, info=info)
    return StudyData(study=study, table=table, path=info["table"])


def _x_axis(study) -> str | None:
    """The grid axis the curves run along: eps if it is one, else the first numeric axis."""
    numeric = [a for a, values in study.grid.items() if all(isinstance(v, (int, float)) for v in values)]
    return "observer.eps" if "observer.eps" in numeric else (numeric[0] if numeric else None)


def _groups(data: StudyData):
    """``(label, rows)`` per combination of the grid axes other than the x axis."""
    df, x = data.table, _x_axis(data.study)
    others = [a for a in data.study.grid if a != x]
    if not others:
        return [("all runs", df)]
    return [(", ".join(f"{a} = {v}" for a, v in zip(others, key if isinstance(key, tuple) else (key,))), rows)
            for key, rows in df.groupby(others, sort=False)]


def left_omega(data: StudyData) -> np.ndarray | None:
    """Per run: 1.0 if it left Omega or did not finish, 0.0 if it stayed inside, NaN if it
    finished without a verdict (its certificate could not be computed); None for a table
    without ``left_omega`` (a study run without ``verify = true``)."""
    df = data.table
    if "left_omega" not in df:
        return None
    left = df["left_omega"].map({True: 1.0, False: 0.0}).to_numpy(dtype=float)
    return np.where(df["status"].isin(FINISHED).to_numpy(), left, 1.0)


def points(data: StudyData) -> list[dict]:
    """One summary row per grid point; ``left_omega`` is the share of its runs with a
    verdict that left Omega (None when no run has one)."""
    df = data.table
    left = left_omega(data)
    out = []
    for point, rows in df.groupby("point", sort=True):
        ok = rows["status"].isin(FINISHED)
        err = rows.loc[ok, ERROR]
        judged = np.array([]) if left is None else left[df.index.get_indexer(rows.index)]
        judged = judged[np.isfinite(judged)]
        out.append({
            "point": int(point),
            "values": {a: rows.iloc[0][a] for a in data.study.grid},
            "runs": len(rows),
            "statuses": rows["status"].value_counts().to_dict(),
            "median": float(err.median()) if len(err) else None,
            "max": float(err.max()) if len(err) else None,
            "left_omega": float(judged.mean()) if judged.size else None,
        })
    return out


def optimum(rows, x: str) -> dict | None:
    """The x value with the smallest median error among finished runs, and whether it is
    interior (neither end of the grid: a real optimum rather than the edge of the search)."""
    finished = rows[rows["status"].isin(FINISHED)]
    if finished.empty:
        return None
    med = finished.groupby(x)[ERROR].median()
    best = med.idxmin()
    values = sorted(rows[x].unique())
    return {"x": float(best), "error": float(med[best]), "interior": values[0] < best < values[-1]}


def tradeoff_figure(data: StudyData, eps_star: EpsStar | None = None):
    """Post-settle max |x - x^d| against the x axis (eps), one curve per group (log-log)."""
    x = _x_axis(data.study)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for i, (label, rows) in enumerate(_groups(data)):
        colour = f"C{i % 10}"
        finished = rows[rows["status"].isin(FINISHED)]
        stats = finished.groupby(x)[ERROR].agg(["median", "min", "max"]).sort_index()
        ax.plot(stats.index, stats["median"], "o-", ms=4, lw=1.1, color=colour, label=label)
        if (stats["max"] > stats["min"]).any():
            ax.fill_between(stats.index, stats["min"], stats["max"], color=colour, alpha=0.15, lw=0)
        lost = sorted(set(rows[x]) - set(stats.index))
        if lost:  # drawn at the curve's lowest level, to show where along x
            level = stats["median"].min() if len(stats) else 1.0
            ax.plot(lost, [level] * len(lost), "x", color=colour, ms=7, ls="none", label="no run finished")
        best = optimum(rows, x)
        if best is not None:
            ax.plot([best["x"]], [best["error"]], "*", ms=13, color=colour, mec="k", mew=0.6,
                    label=f"smallest: {best['error']:.3g} m at {best['x']:.3g}")
    for key, colour in (("khalil", "C3"), ("lmi", "C2")):
        value = getattr(eps_star, key) if eps_star is not None else None
        if value and x == "observer.eps":
            ax.axvline(value, color=colour, lw=1.3, label=f"certified eps* ({key}) = {value:.3g} s")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(f"{x} [s]" if x == "observer.eps" else str(x))
    ax.set_ylabel("post-settle max |x - x^d| [m]")
    ax.legend(loc="best", fontsize=7)
    fig.tight_layout()
    return fig


def distribution_figure(data: StudyData):
    """The error across the draws, one box per grid point (finished runs)."""
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    df = data.table
    boxes, labels = [], []
    for point, rows in df.groupby("point", sort=True):
        err = rows.loc[rows["status"].isin(FINISHED), ERROR].to_numpy()
        boxes.append(err if err.size else np.array([np.nan]))
        labels.append(str(int(point)))
    ax.boxplot(boxes, tick_labels=labels, showfliers=True)
    ax.set_yscale("log")
    ax.set_xlabel("grid point (see the table)")
    ax.set_ylabel("post-settle max |x - x^d| [m]")
    fig.tight_layout()
    return fig


def omega_figure(data: StudyData):
    """Share of runs that left Omega (or did not finish), per grid point; None without a
    ``left_omega`` column. A point none of whose runs has a verdict gets no bar."""
    if left_omega(data) is None:
        return None
    rows = points(data)
    fig, ax = plt.subplots(figsize=(6.4, 3.0))
    ax.bar([str(r["point"]) for r in rows], [np.nan if r["left_omega"] is None else r["left_omega"] for r in rows],
           color="C3")
    ax.set_ylim(0, 1)
    ax.set_xlabel("grid point (see the table)")
    ax.set_ylabel("P(leave Omega)")
    fig.tight_layout()
    return fig


def figures(data: StudyData, certificate: Certificate) -> dict:
    """The section's figures by HTML id (the Omega figure only with ``verify = true``)."""
    drawn = (tradeoff_figure(data, certificate.eps_star) if _x_axis(data.study) else None,
             distribution_figure(data), omega_figure(data))
    return {key: fig for key, fig in zip(FIGURE_IDS, drawn) if fig is not None}


def context(data: StudyData, certificate: Certificate) -> dict:
    """What the template ``study.html.j2`` reads."""
    study = data.study
    x = _x_axis(study)
    left = left_omega(data)
    best = [{"group": label, **b} for label, rows in _groups(data) if x and (b := optimum(rows, x))]
    return {
        "name": study.name, "base": study.base_source, "table": data.path, "runs": len(data.table),
        "axes": list(study.grid), "x": x, "draws": study.draws, "seed": study.seed,
        "parameters": [(p.path, p.kind, p.value) for p in study.parameters],
        "points": points(data), "best": best, "verified": left is not None,
        "unjudged": 0 if left is None else int(np.isnan(left).sum()),
        "statuses": data.table["status"].value_counts().to_dict(),
        "eps_star": certificate.eps_star,
    }
