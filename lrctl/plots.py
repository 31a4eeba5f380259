"""Figures of a simulation, shared by ``lrctl simulate`` and ``lrctl report``.

matplotlib is imported here only, so commands that draw nothing do not pay for it. SVG
output is deterministic (a fixed ``svg.hashsalt``, no date in the metadata), so the same
run gives byte-identical figures.
"""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .output import atomic_write_bytes  # noqa: E402

plt.rcParams.update({
    "svg.hashsalt": "lrctl",
    "svg.fonttype": "path",
    "figure.dpi": 100,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "font.size": 9,
})

_METADATA = {"svg": {"Date": None, "Creator": "lrctl"}, "png": {"Software": "lrctl"}}


def figure_bytes(fig, fmt: str) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, metadata=_METADATA[fmt], bbox_inches="tight")
    return buf.getvalue()


def figure_svg(fig) -> str:
    """The figure as an SVG document (for inlining in HTML); closes the figure."""
    text = figure_bytes(fig, "svg").decode("utf-8")
    plt.close(fig)
    start = text.find("<svg")
    return text[start:]


def save_figure(fig, stem) -> list[Path]:
    """Write ``stem.png`` and ``stem.svg`` atomically; closes the figure."""
    stem = Path(stem)
    paths = [atomic_write_bytes(stem.with_suffix(f".{fmt}"), figure_bytes(fig, fmt)) for fmt in ("png", "svg")]
    plt.close(fig)
    return paths


def tracking_figure(result, *, title: str | None = None):
    """The paper's Fig. 2: x, y, alpha and beta, desired against actual."""
    s, t = result.series, result.t
    fig, axes = plt.subplots(4, 1, figsize=(6.4, 7.2), sharex=True)
    panels = (
        ("x", "x_d", "x_P [m]", "x^d"), ("y", "y_d", "y_P [m]", "y^d"),
        ("alpha", "alpha_d", r"$\alpha$ [rad]", r"$\alpha^d$"), ("beta", "beta_c", r"$\beta$ [rad]", r"$\beta^c$"),
    )
    for ax, (actual, desired, label, dlabel) in zip(axes, panels):
        ax.plot(t, s[desired], "k--", lw=1.2, label=f"desired ${dlabel.strip('$')}$" if "$" not in dlabel else f"desired {dlabel}")
        ax.plot(t, s[actual], "C0", lw=1.0, label="actual")
        ax.set_ylabel(label)
        ax.legend(loc="upper right", fontsize=7)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title or f"Tracking, mode {result.mode}, eps = {result.eps:g} s")
    fig.tight_layout()
    return fig


def estimation_figure(result):
    """Estimation errors of the EHGO, per channel (true minus estimate)."""
    s, t = result.series, result.t
    fig, axes = plt.subplots(3, 1, figsize=(6.4, 6.0), sharex=True)
    groups = (
        ("position error  e1 - e1^", ("e1_x_err", "e1_y_err", "e1_alpha_err", "beta1_err")),
        ("velocity error  e2 - e2^", ("e2_x_err", "e2_y_err", "e2_alpha_err", "beta2_err")),
        ("disturbance  sigma - sigma^", ("sigma_x_err", "sigma_y_err", "sigma_alpha_err", "varsigma_beta_err")),
    )
    for ax, (label, names) in zip(axes, groups):
        for name, lab in zip(names, ("x", "y", "alpha", "beta")):
            ax.plot(t, s[name], lw=0.9, label=lab)
        ax.set_ylabel(label, fontsize=8)
        ax.set_yscale("symlog", linthresh=1e-4)
        ax.legend(loc="upper right", fontsize=7, ncol=4)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"EHGO estimation errors, eps = {result.eps:g} s")
    fig.tight_layout()
    return fig
