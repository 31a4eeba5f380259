"""Figures that only the report draws, and the SVG that goes inline into its HTML.

The figures of a single run (the paper's Fig. 2 and the estimation errors) come from
:mod:`lrctl.plots`, which also fixes the rcParams that make the SVG deterministic; this
module adds the Lyapunov levels, the eps sweep, the observer poles, a sketch of the system,
the reference and disturbances, and the model's equations rendered with mathtext. Every
function takes numbers that :mod:`lrctl.report.build` computed and returns a matplotlib
figure; :func:`inline_svg` turns one into an SVG fragment for the HTML.
"""

from __future__ import annotations

import re

import numpy as np
from matplotlib.lines import Line2D

from ..plots import figure_svg, plt
from ..reference import disturbance_derivatives
from ..scenario import CHANNELS

_METADATA = re.compile(r"\s*<metadata>.*?</metadata>", re.DOTALL)
_ID = re.compile(r'\bid="([^"]+)"')
_REF = re.compile(r'(href="#|url\(#)([^")]+)')

#: Colours of the three eps* estimates in the sweep figure.
_EPS_STAR_STYLE = {"khalil": ("C3", "certified (Khalil)"), "lmi": ("C2", "certified (LMI)"),
                   "empirical": ("C1", "empirical")}
_CHANNEL_COLOURS = ("C0", "C4", "C5", "C9")


def inline_svg(fig, prefix: str) -> str:
    """The figure as an SVG fragment for inlining into HTML; closes the figure.

    The RDF metadata is dropped (it names external vocabularies), and every ``id`` and
    every reference to one (``href="#..."``, ``url(#...)``) gets ``prefix`` so that
    several figures can share one document without their ids colliding.
    """
    svg = _METADATA.sub("", figure_svg(fig))
    svg = _ID.sub(lambda m: f'id="{prefix}-{m.group(1)}"', svg)
    return _REF.sub(lambda m: f"{m.group(1)}{prefix}-{m.group(2)}", svg)


# --------------------------------------------------------------------------- scenario


def reference_figure(result):
    """The reference pose q^d(t) and the disturbances sigma_q, sigma_beta of a run."""
    t, s = result.t, result.series
    terms = result.scenario.disturbance.as_array()
    sigma = np.array([disturbance_derivatives(ti, terms, 0)[0] for ti in t]).reshape(-1, 4)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6.4, 4.2), sharex=True)
    for name, label in (("x_d", "$x^d$ [m]"), ("y_d", "$y^d$ [m]"), ("alpha_d", r"$\alpha^d$ [rad]")):
        top.plot(t, s[name], lw=1.1, label=label)
    top.set_ylabel("reference")
    top.legend(loc="upper right", fontsize=7)
    labels = (r"$\sigma_x$ [m/s$^2$]", r"$\sigma_y$ [m/s$^2$]",
              r"$\sigma_\alpha$ [rad/s$^2$]", r"$\sigma_\beta$ [rad/s$^2$]")
    for j, label in enumerate(labels):
        bottom.plot(t, sigma[:, j], lw=0.9, label=label)
    bottom.set_ylabel("disturbance")
    bottom.set_xlabel("t [s]")
    bottom.legend(loc="upper right", fontsize=7, ncol=4)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------- model


def _measure(fig, text: str, fontsize: float):
    """Width, ascent and descent [px] of a mathtext string in ``fig``."""
    artist = fig.text(0, 0, text, fontsize=fontsize, va="baseline")
    bbox = artist.get_window_extent(fig.canvas.get_renderer())
    artist.remove()
    return bbox.width, bbox.y1, -bbox.y0


def math_figure(lhs: str, rows, *, fontsize: float = 10.0, brackets: bool = True,
                align: str = "center"):
    """An equation ``lhs = [rows]`` laid out on a grid, each cell set in mathtext.

    Parameters
    ----------
    lhs : str
        Mathtext left of the matrix, e.g. ``r"$M(\\alpha) =$"``; empty for none.
    rows : list of list of str
        Mathtext cells, one inner list per row (a column vector has one cell per row).
    brackets : bool, optional
        Draw square brackets around the grid (a matrix); False for a list of equations.
    align : {"center", "left"}
        Horizontal alignment in a column.
    """
    fig = plt.figure(figsize=(1, 1))
    pad, gap = 6.0, 18.0
    sizes = [[_measure(fig, cell, fontsize) for cell in row] for row in rows]
    widths = [max(sizes[i][j][0] for i in range(len(rows))) for j in range(len(rows[0]))]
    ascent = max(s[1] for row in sizes for s in row)
    descent = max(s[2] for row in sizes for s in row)
    row_h = (ascent + descent) * 1.35
    lhs_w = _measure(fig, lhs, fontsize)[0] + gap / 2 if lhs else 0.0
    bracket = 8.0 if brackets else 0.0
    grid_w = sum(widths) + gap * (len(widths) - 1)
    W = pad + lhs_w + 2 * bracket + grid_w + pad + (4.0 if brackets else 0.0)
    H = 2 * pad + row_h * len(rows)
    fig.set_size_inches(W / fig.dpi, H / fig.dpi)
    mid = H / 2

    def place(x, y, text, ha):
        fig.text(x / W, y / H, text, fontsize=fontsize, ha=ha, va="baseline")

    if lhs:
        place(pad, mid - (ascent - descent) / 2, lhs, "left")
    x0 = pad + lhs_w + bracket + 2.0
    for i, row in enumerate(rows):
        baseline = H - pad - row_h * i - (row_h - ascent - descent) / 2 - ascent
        x = x0
        for cell, w in zip(row, widths):
            place(x + w / 2 if align == "center" else x, baseline, cell, align)
            x += w + gap
    if brackets:
        top, bottom = H - pad, pad
        for edge, sign in ((x0 - 2.0, 1), (x0 + grid_w + 2.0, -1)):
            xs = np.array([edge + sign * bracket * 0.6, edge, edge, edge + sign * bracket * 0.6])
            fig.add_artist(Line2D(xs / W, np.array([top, top, bottom, bottom]) / H, color="k", lw=1.0))
    return fig


def model_figures() -> dict[str, object]:
    """M, C, G and tau of paper §II (with analysis.md §1's geometry) and the flat map.

    Returns ``{"M": fig, "C": fig, "G": fig, "tau": fig, "flat": fig}``.
    """
    c, s = r"c_\alpha", r"s_\alpha"
    M = [["$m$", "$0$", f"$-a\\,{c}$"], ["$0$", "$m$", f"$-a\\,{s}$"],
         [f"$-a\\,{c}$", f"$-a\\,{s}$", "$J$"]]
    C = [["$0$", "$0$", f"$a\\,\\dot\\alpha\\,{s}$"], ["$0$", "$0$", f"$-a\\,\\dot\\alpha\\,{c}$"],
         ["$0$", "$0$", "$0$"]]
    G = [["$0$"], ["$m\\,g$"], [f"$-a\\,g\\,{s}$"]]
    tau = [[f"$u_3\\,{c} - u_1 \\sin\\beta$"], [f"$u_3\\,{s} + u_1 \\cos\\beta$"],
           [r"$u_1\,L\,\sin(\beta - \alpha)$"]]
    flat = [
        [r"$\tau^d = M(\alpha^d)\,\ddot q^d + C(\alpha^d, \dot\alpha^d)\,\dot q^d + G(\alpha^d)$"],
        [r"$u_3^d = \tau^d_1 \cos\alpha^d + \tau^d_2 \sin\alpha^d + \tau^d_3 / L$"],
        [r"$u_1^d = \sqrt{(u_3^d \cos\alpha^d - \tau^d_1)^2 + (\tau^d_2 - u_3^d \sin\alpha^d)^2}$"],
        [r"$\beta^d = \mathrm{atan2}(u_3^d \cos\alpha^d - \tau^d_1,\ \tau^d_2 - u_3^d \sin\alpha^d)$"],
        [r"$u_2^d = I_Q\,\ddot\beta^d$"],
    ]
    return {
        "M": math_figure(r"$M(\alpha) =$", M),
        "C": math_figure(r"$C(\alpha, \dot\alpha) =$", C),
        "G": math_figure(r"$G(\alpha) =$", G),
        "tau": math_figure(r"$\tau(u_1, u_3, \beta, \alpha) =$", tau),
        "flat": math_figure("", flat, brackets=False, align="left"),
    }


# --------------------------------------------------------------------------- runs


def lyapunov_figure(results, c_e: float, c_beta: float):
    """``V_e(t)/c_e`` and ``V_beta(t)/c_beta`` on a log axis; 1 is the boundary of Omega.

    Parameters
    ----------
    results : dict of label -> Simulation
        Runs to compare (e.g. ``{"ehgo": ..., "nominal": ...}``); the first is drawn solid.
    c_e, c_beta : float
        Levels of Omega_e and Omega_beta from the certificate.
    """
    fig, axes = plt.subplots(2, 1, figsize=(6.4, 4.6), sharex=True)
    for ax, key, level, label in ((axes[0], "V_e", c_e, r"$V_e / c_e$"),
                                  (axes[1], "V_beta", c_beta, r"$V_\beta / c_\beta$")):
        ratios = {name: result.series[key] / level for name, result in results.items()}
        for k, (name, ratio) in enumerate(ratios.items()):
            ax.plot(results[name].t, ratio, lw=1.0, ls="-" if k == 0 else "--", label=name)
        ax.axhline(1.0, color="k", lw=1.0, ls=":", label=r"boundary of $\Omega$")
        ax.set_yscale("log")
        ax.set_ylim(*_log_limits(np.concatenate(list(ratios.values()))))
        ax.set_ylabel(label)
        ax.legend(loc="lower right", fontsize=7)
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    return fig


def _log_limits(values, decades: float = 10.0) -> tuple[float, float]:
    """Log-axis limits that show the positive ``values`` and 1, over at most ``decades``."""
    positive = values[np.isfinite(values) & (values > 0)]
    top = max(float(positive.max()) if positive.size else 1.0, 1.0) * 3.0
    bottom = float(positive.min()) if positive.size else top * 1e-3
    return max(bottom / 3.0, top * 10.0 ** -decades), top


def eps_sweep_figure(sweep, fit, eps_star: dict, eps: float):
    """Post-settle max tracking error against eps on log-log axes.

    Parameters
    ----------
    sweep : list of dict
        One row per eps: ``eps``, ``ok`` and ``errors`` (channel -> post-settle max, or
        None for a run that diverged).
    fit : dict or None
        ``{"slope", "intercept", "eps": [...]}`` of the least-squares line through
        ``log err_x`` against ``log eps``, drawn over the eps it was fitted on.
    eps_star : dict
        ``khalil``, ``lmi``, ``empirical`` [s] (None when not available), drawn as
        vertical lines.
    eps : float
        The scenario's eps [s], marked too.
    """
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ok = [r for r in sweep if r["ok"]]
    for channel, colour in zip(CHANNELS, _CHANNEL_COLOURS):
        ax.plot([r["eps"] for r in ok], [r["errors"][channel] for r in ok], "o-", ms=4, lw=1.0,
                color=colour, label=f"max |{channel} error| after settle")
    for r in sweep:
        if not r["ok"]:
            ax.axvline(r["eps"], color="k", lw=0.8, alpha=0.4)
            ax.annotate("diverged", (r["eps"], 0.5), xycoords=("data", "axes fraction"),
                        rotation=90, fontsize=7, ha="right", va="center")
    if fit is not None:
        xs = np.array([min(fit["eps"]), max(fit["eps"])])
        ax.plot(xs, np.exp(fit["intercept"]) * xs ** fit["slope"], "k--", lw=1.2,
                label=f"fit on x: slope {fit['slope']:.3f}")
    for key, (colour, label) in _EPS_STAR_STYLE.items():
        value = eps_star.get(key)
        if value:
            ax.axvline(value, color=colour, lw=1.4, label=f"eps* {label} = {value:.4g} s")
    ax.axvline(eps, color="0.3", lw=1.0, ls=":", label=f"scenario eps = {eps:.4g} s")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("eps [s]")
    ax.set_ylabel("post-settle max error [m or rad]")
    ax.legend(loc="best", fontsize=7)
    fig.tight_layout()
    return fig


def poles_figure(scenario, eps_values):
    """Observer poles ``p_i / eps`` in the complex plane, with the slow poles of A_e, A_beta.

    The scenario's eps is drawn large; the other ``eps_values`` small and labelled, to show
    how the observer moves away from the plant's time scale as eps shrinks.
    """
    poles = np.asarray(scenario.observer.poles, dtype=complex)
    eps0 = scenario.observer.eps
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    shown = [poles / eps0]
    for e in sorted(set(eps_values) - {eps0}):
        p = poles / e
        shown.append(p)
        ax.plot(p.real, p.imag, "o", ms=3, color="0.6", mfc="none")
        ax.annotate(f"{e:g} s", (p.real.min(), p.imag.max()), textcoords="offset points",
                    xytext=(0, 6), fontsize=6, ha="center", va="bottom", rotation=90, color="0.4")
    p = shown[0]
    ax.plot(p.real, p.imag, "o", ms=8, color="C0",
            label=f"observer, eps = {eps0:g} s (x3 per channel, 4 channels)")
    for A, marker, label in ((scenario.gains.platform_matrix(), "s", "A_e (platform loop)"),
                             (scenario.gains.carrier_matrix(), "D", "A_beta (carrier loop)")):
        eig = np.linalg.eigvals(A)
        shown.append(eig)
        ax.plot(eig.real, eig.imag, marker, ms=7, mfc="none", label=label)
    allp = np.concatenate(shown)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xscale("symlog", linthresh=1.0)
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_xlim(3.0 * allp.real.min(), 1.0)
    span = max(10.0, 3.0 * float(np.abs(allp.imag).max()))
    ax.set_ylim(-span, span)
    ax.set_xlabel("Re [1/s]")
    ax.set_ylabel("Im [1/s]")
    ax.legend(loc="lower left", fontsize=7)
    fig.tight_layout()
    return fig


def sketch_figure(result, instants):
    """The system at a few instants: carrier, rod, platform and both thrusts.

    Thrust arrows have length ``L u / (m g)`` (a thrust equal to the total weight is one rod
    length); the dashed curve is the desired platform path.
    """
    s = result.series
    plant = result.scenario.plant
    L, weight = plant.L, plant.m * plant.g
    fig, axes = plt.subplots(1, len(instants), figsize=(1.6 * len(instants) + 0.4, 3.2),
                             sharex=True, sharey=True)
    for ax, t in zip(np.atleast_1d(axes), instants):
        i = min(int(np.searchsorted(result.t, t)), result.t.size - 1)
        xp, yp, al, be = (float(s[k][i]) for k in ("x", "y", "alpha", "beta"))
        xq, yq = xp - L * np.sin(al), yp + L * np.cos(al)
        ax.plot(s["x_d"], s["y_d"], "--", color="0.7", lw=0.8)
        ax.plot([xp, xq], [yp, yq], color="0.3", lw=1.5)
        _bar(ax, xq, yq, be, 0.30 * L, "C0")
        _bar(ax, xp, yp, al, 0.15 * L, "C3")
        for (x0, y0, angle, u, colour) in ((xq, yq, be + np.pi / 2, s["u1"][i], "C0"),
                                           (xp, yp, al, s["u3"][i], "C3")):
            n = L * float(u) / weight
            ax.annotate("", (x0 + n * np.cos(angle), y0 + n * np.sin(angle)), (x0, y0),
                        arrowprops={"arrowstyle": "-|>", "color": colour, "lw": 1.0})
        ax.set_title(f"t = {result.t[i]:.3g} s", fontsize=8)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
    np.atleast_1d(axes)[0].set_ylabel("y [m]")
    handles = [Line2D([], [], color="C0", lw=3, label="carrier (thrust u1)"),
               Line2D([], [], color="C3", lw=3, label="platform (thrust u3)"),
               Line2D([], [], color="0.3", lw=1.5, label="rod"),
               Line2D([], [], color="0.7", ls="--", label="desired platform path")]
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=7)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return fig


def _bar(ax, x, y, angle, half, colour):
    """A rigid body as a bar of half-length ``half`` along ``angle`` with rotor dots."""
    dx, dy = half * np.cos(angle), half * np.sin(angle)
    ax.plot([x - dx, x + dx], [y - dy, y + dy], color=colour, lw=3, solid_capstyle="round")
    ax.plot([x - dx, x + dx], [y - dy, y + dy], "o", color=colour, ms=3)
