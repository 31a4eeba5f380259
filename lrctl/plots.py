"""Figures of a simulation, shared by ``lrctl simulate`` and ``lrctl report``.

matplotlib is imported here only, so commands that draw nothing do not pay for it. SVG
output is deterministic (a fixed ``svg.hashsalt``, no date in the metadata), so the same
run gives byte-identical figures. Colours are the Okabe-Ito palette, which stays
distinguishable under the common colour-vision deficiencies; desired and actual signals
also differ in line style, so the figures read in grey too.
"""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from cycler import cycler  # noqa: E402
from matplotlib.ticker import LogLocator, NullFormatter  # noqa: E402

from .output import atomic_write_bytes  # noqa: E402

#: Okabe & Ito (2008): blue, vermillion, bluish green, orange, reddish purple, sky blue,
#: yellow, black.
PALETTE = ("#0072B2", "#D55E00", "#009E73", "#E69F00", "#CC79A7", "#56B4E9", "#F0E442", "#000000")
#: Colour of each channel, the same in every figure.
CHANNEL_COLOURS = {"x": PALETTE[0], "y": PALETTE[1], "alpha": PALETTE[2], "beta": PALETTE[4]}
#: Resolution of the PNG files (the SVG files are vector).
PNG_DPI = 300

plt.rcParams.update({
    "svg.hashsalt": "lrctl",
    "svg.fonttype": "path",
    "figure.dpi": 100,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "font.size": 9,
    "axes.prop_cycle": cycler(color=PALETTE),
    "legend.framealpha": 0.9,
})

_METADATA = {"svg": {"Date": None, "Creator": "lrctl"}, "png": {"Software": "lrctl"}}
_CHANNELS = (("x", "$x_P$", "m"), ("y", "$y_P$", "m"), ("alpha", r"$\alpha$", "rad"),
             ("beta", r"$\beta$", "rad"))


def figure_bytes(fig, fmt: str) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, metadata=_METADATA[fmt], bbox_inches="tight",
                dpi=PNG_DPI if fmt == "png" else None)
    return buf.getvalue()


def figure_svg(fig) -> str:
    """The figure as an SVG document (for inlining in HTML); closes the figure."""
    text = figure_bytes(fig, "svg").decode("utf-8")
    plt.close(fig)
    start = text.find("<svg")
    return text[start:]


def save_figure(fig, stem) -> list[Path]:
    """Write ``stem.png`` (300 dpi) and ``stem.svg`` atomically; closes the figure."""
    stem = Path(stem)
    paths = [atomic_write_bytes(stem.with_suffix(f".{fmt}"), figure_bytes(fig, fmt)) for fmt in ("png", "svg")]
    plt.close(fig)
    return paths


#: The most points a curve of a run is drawn with (the figures stay small and quick to print).
MAX_POINTS = 2000


def decimation(n: int) -> slice:
    """Every k-th of ``n`` samples, so that a curve has at most :data:`MAX_POINTS` points."""
    return slice(None, None, max(1, -(-n // MAX_POINTS)))


def decimated(result):
    """``(t, series)`` of a run at :func:`decimation`'s samples."""
    every = decimation(result.t.size)
    return result.t[every], {name: v[every] for name, v in result.series.items()}


def tracking_figure(result, *, title: str | None = None):
    """The paper's Fig. 2: x, y, alpha and beta, desired against actual, each with its error.

    Each signal has a panel with the desired (black, dashed) and actual (coloured) curves,
    and under it a panel with the tracking error actual - desired in the same unit. beta is
    compared with the command the controller used. ``title=""`` draws no title (the report
    puts it in the caption).
    """
    t, s = decimated(result)
    fig, axes = plt.subplots(8, 1, figsize=(6.4, 9.0), sharex=True,
                             gridspec_kw={"height_ratios": [2.2, 1] * 4, "hspace": 0.12})
    desired = {"x": ("x_d", "$x^d$"), "y": ("y_d", "$y^d$"), "alpha": ("alpha_d", r"$\alpha^d$"),
               "beta": ("beta_c", r"$\beta^c$")}
    for k, (name, symbol, unit) in enumerate(_CHANNELS):
        top, bottom = axes[2 * k], axes[2 * k + 1]
        key, dlabel = desired[name]
        colour = CHANNEL_COLOURS[name]
        top.plot(t, s[key], color="k", ls="--", lw=1.3, label=f"desired {dlabel}")
        top.plot(t, s[name], color=colour, lw=1.0, label=f"actual {symbol}")
        top.set_ylabel(f"{symbol} [{unit}]")
        top.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0)
        bottom.plot(t, s[name] - s[key], color=colour, lw=0.9)
        bottom.axhline(0.0, color="k", lw=0.6)
        bottom.set_ylabel(f"error\n[{unit}]", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    if title != "":
        fig.suptitle(title or f"Tracking, mode {result.mode}, ε = {result.eps:g} s")
    fig.align_ylabels(axes)
    fig.subplots_adjust(left=0.13, right=0.80, top=0.95 if title != "" else 0.98, bottom=0.06)
    return fig


#: Series of the estimation errors: (group label, unit of each channel, series names).
ESTIMATION_GROUPS = (
    ("position", ("m", "m", "rad", "rad"), ("e1_x_err", "e1_y_err", "e1_alpha_err", "beta1_err")),
    ("velocity", ("m/s", "m/s", "rad/s", "rad/s"), ("e2_x_err", "e2_y_err", "e2_alpha_err", "beta2_err")),
    ("disturbance", ("m/s²", "m/s²", "rad/s²", "rad/s²"),
     ("sigma_x_err", "sigma_y_err", "sigma_alpha_err", "varsigma_beta_err")),
)


def estimation_figure(result, *, title: str | None = None, decades: float = 5.0):
    """|true - estimate| of the EHGO per channel on a log axis, one panel per order.

    The lower limit sits ``decades`` below the largest error of the panel, so the instants
    where an error crosses zero show as dips rather than stretching the axis to 1e-16.
    """
    t, s = decimated(result)
    fig, axes = plt.subplots(3, 1, figsize=(6.4, 6.4), sharex=True)
    for ax, (group, units, names) in zip(axes, ESTIMATION_GROUPS):
        top = 0.0
        for name, unit, (channel, symbol, _) in zip(names, units, _CHANNELS):
            err = np.abs(s[name])
            top = max(top, float(np.nanmax(err)) if err.size else 0.0)
            ax.plot(t, np.maximum(err, 1e-300), lw=0.9, color=CHANNEL_COLOURS[channel],
                    label=f"{symbol} [{unit}]")
        ax.set_yscale("log")
        top = top if top > 0 else 1.0
        ax.set_ylim(top * 10.0 ** -decades, top * 3.0)
        ax.yaxis.set_major_locator(LogLocator(base=10.0, numticks=6))
        ax.yaxis.set_minor_formatter(NullFormatter())
        ax.set_ylabel(f"|{group} error|", fontsize=8)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0)
    axes[-1].set_xlabel("t [s]")
    if title != "":
        fig.suptitle(title or f"EHGO estimation errors |true − estimate|, ε = {result.eps:g} s")
    fig.subplots_adjust(left=0.12, right=0.78, top=0.94 if title != "" else 0.98, bottom=0.08, hspace=0.12)
    return fig
