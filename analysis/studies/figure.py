#!/usr/bin/env python
"""Draw a study's eps trade-off (the first figure of ``lrctl report --study``) as an SVG file.

This is how the README's ``analysis/studies/eps_noise.svg`` is made::

    python analysis/studies/figure.py analysis/studies/eps_noise.toml analysis/studies/eps_noise.svg

The sweep is run, or resumed from ``--out`` (as ``lrctl sweep --out``); the certified eps*
lines are those of ``lrctl.verify`` on the study's base scenario (the certificate of the
continuous, noise-free model: ``[implementation]`` and ``[measurement]`` do not enter it).
The figure is :func:`lrctl.reporting.study.tradeoff_figure`, the report's own, so the README
and the report cannot disagree. The file is written atomically.
"""

from __future__ import annotations

import argparse
import sys

import lrctl
from lrctl.output import atomic_write_text
from lrctl.plots import figure_svg
from lrctl.reporting.study import gather_study, tradeoff_figure


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("spec", help="the study file (lrctl sweep SPEC)")
    parser.add_argument("svg", help="the SVG file to write")
    parser.add_argument("--out", default="sweep-out", help="folder of the study's table (as lrctl sweep --out)")
    args = parser.parse_args(argv)
    data = gather_study(args.spec, args.out, log=lambda m: print(m, file=sys.stderr))
    cert = lrctl.verify(data.study.base)
    print(f"certified eps*: Khalil {cert.eps_star.khalil:.4g} s, LMI {cert.eps_star.lmi:.4g} s", file=sys.stderr)
    atomic_write_text(args.svg, figure_svg(tradeoff_figure(data, cert.eps_star)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
