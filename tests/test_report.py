"""`lrctl report`: one self-contained HTML file and the same report as PDF.

One report is built per session, through the CLI, for the default scenario with a reduced
eps grid (so the empirical bracket and the sweep are in it, at a fraction of the cost) and
a scenario name with markup in it (so the escaping is tested on the real thing). The
numbers it must show are taken from `lrctl verify --empirical --json` on the same file.
A second, short scenario is gathered in-process for the tests of rendering alone.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from html.parser import HTMLParser

import pytest
from markupsafe import escape

from lrctl.exceptions import ConfigError
from lrctl.report import build
from lrctl.scenario import dumps

from conftest import run_lrctl

slow = pytest.mark.slow

NAME = "paper <script>alert(1)</script>"
GRID = [0.005, 0.01, 0.02]
SECTIONS = ("summary", "scenario", "model", "certificate", "figures", "errata", "reproducibility")
FIGURES = ("fig-reference", "math-M", "math-C", "math-G", "math-tau", "math-flat",
           "fig-tracking-ehgo", "fig-tracking-nominal", "fig-estimation", "fig-lyapunov",
           "fig-eps-sweep", "fig-poles", "fig-sketch")
VOID = {"meta", "br", "col", "img", "hr", "link", "input", "source", "wbr"}
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


class Outline(HTMLParser):
    """Ids in document order, the enclosing figure of every <svg>, every attribute, and
    unbalanced tags (the HTML part only: SVG content is checked by its root)."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.ids, self.svg_parents, self.attributes, self.errors = [], [], [], []
        self.stack, self.in_svg = [], 0
        self.text = []

    def handle_starttag(self, tag, attrs):
        self.attributes += attrs
        ident = dict(attrs).get("id")
        if not self.in_svg and ident:
            self.ids.append(ident)
        if tag == "svg":
            if not self.in_svg:
                self.svg_parents.append(next((i for t, i in reversed(self.stack) if t == "figure"), None))
            self.in_svg += 1
        if tag not in VOID:
            self.stack.append((tag, ident))

    def handle_startendtag(self, tag, attrs):
        self.attributes += attrs

    def handle_endtag(self, tag):
        if tag in VOID:
            return
        if not self.stack or self.stack[-1][0] != tag:
            self.errors.append(f"</{tag}> closes {self.stack[-1] if self.stack else 'nothing'}")
            return
        self.stack.pop()
        if tag == "svg":
            self.in_svg -= 1

    def handle_data(self, data):
        if not self.in_svg:
            self.text.append(data)


@pytest.fixture(scope="session")
def scenario_file(tmp_path_factory, default_sc):
    sc = default_sc.replace(**{"name": NAME, "certificate.eps_grid": GRID})
    path = tmp_path_factory.mktemp("report-scenario") / "scenario.toml"
    path.write_text(dumps(sc), encoding="utf-8")
    return path


@pytest.fixture(scope="session")
def report(tmp_path_factory, scenario_file):
    """``lrctl report SCENARIO --out DIR`` (html and pdf, --empirical by default)."""
    out = tmp_path_factory.mktemp("report")
    proc = run_lrctl("report", scenario_file, "--out", out, timeout=600)
    assert proc.returncode == 0, proc.stderr
    html = sorted(out.glob("*.html"))
    pdf = sorted(out.glob("*.pdf"))
    assert len(html) == 1 and len(pdf) == 1, list(out.iterdir())
    assert f"wrote {html[0]}" in proc.stdout and f"wrote {pdf[0]}" in proc.stdout
    return {"html": html[0], "pdf": pdf[0], "text": html[0].read_text(encoding="utf-8")}


@pytest.fixture(scope="session")
def verify_doc(scenario_file):
    """What `lrctl verify --empirical --json` prints for the same scenario."""
    proc = run_lrctl("verify", scenario_file, "--empirical", "--json", timeout=600)
    assert proc.returncode in (0, 1), proc.stderr
    return json.loads(proc.stdout)


@pytest.fixture(scope="session")
def outline(report):
    parser = Outline()
    parser.feed(report["text"])
    parser.close()
    return parser


@pytest.fixture(scope="session")
def pdf_text(report):
    from pypdf import PdfReader

    reader = PdfReader(report["pdf"])
    return len(reader.pages), "\n".join(page.extract_text() for page in reader.pages)


@pytest.fixture(scope="session")
def short_data(default_sc):
    """A 3 s run of the default scenario gathered in-process without --empirical."""
    sc = default_sc.replace(**{"simulation.t_final": 3.0})
    return build.gather(sc, empirical=False, command_line="lrctl report short.toml")


# --------------------------------------------------------------------------- structure


@slow
def test_html_parses_with_every_section_in_reading_order(outline):
    assert outline.errors == []
    assert [t for t, _ in outline.stack] == [], "unclosed tags"
    positions = [outline.ids.index(s) for s in SECTIONS]
    assert positions == sorted(positions)


@slow
def test_every_figure_is_inline_svg_in_its_figure(outline):
    for key in FIGURES:
        assert key in outline.ids
        assert key in outline.svg_parents, f"{key} holds no <svg>"
    # Ids inside the figures are prefixed, so several figures never collide.
    assert len(outline.ids) == len(set(outline.ids))


@slow
def test_references_no_external_resource_and_has_no_script(report, outline):
    text = report["text"]
    links = [v for k, v in outline.attributes if k in ("src", "href", "xlink:href") and v]
    assert links, "the figures reference their glyphs and clip paths"
    assert all(v.startswith("#") for v in links), [v for v in links if not v.startswith("#")][:5]
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:|//)""", text, re.I)
    assert not re.search(r"<script|<link|<iframe|<object|<embed|@import|url\((?!#)", text, re.I)
    assert not any(k.startswith("on") for k, _ in outline.attributes), "event handlers are JavaScript"


@slow
def test_a_scenario_name_with_markup_comes_out_escaped(report):
    text = report["text"]
    assert "<script" not in text.lower()
    assert "paper &lt;script&gt;alert(1)&lt;/script&gt;" in text
    # The file name is made safe too.
    assert report["html"].name == "paper_script_alert_1_script.html"


@slow
def test_the_css_is_inline_with_print_rules(report):
    style = re.search(r"<style>(.*?)</style>", report["text"], re.S).group(1)
    assert "@page" in style and "&gt;" not in style and "&#34;" not in style


# --------------------------------------------------------------------------- numbers


@slow
def test_shows_the_numbers_verify_prints(report, verify_doc):
    text = report["text"]
    for key in ("c_e", "c_beta", "delta_max"):
        assert f"<code>{json.dumps(verify_doc[key])}</code>" in text, key
    for key, value in verify_doc["eps_star"].items():
        assert f"<code>{json.dumps(value)}</code>" in text, key
    for check in verify_doc["checks"]:
        assert str(escape(check["name"])) in text
    assert text.count('class="pass"') + text.count('class="fail"') >= len(verify_doc["checks"])


@slow
def test_the_empirical_bracket_and_the_sweep_are_in_it(report, verify_doc):
    text = report["text"]
    assert "Empirical bracket" in text
    assert verify_doc["empirical"] is not None
    for run in verify_doc["empirical"]["runs"]:
        assert build.fmt(run["eps"], "s") in text
    if verify_doc["eps_star"]["empirical"] is not None:
        assert f"empirical ε* (simulation): {build.fmt(verify_doc['eps_star']['empirical'], 's')}" in text
    assert "least-squares fit on the x error" in text


@slow
def test_pdf_has_pages_and_the_values_verify_prints(pdf_text, verify_doc):
    pages, text = pdf_text
    assert pages >= 5
    flat = re.sub(r"\s+", "", text)
    values = {"c_e": verify_doc["c_e"], "c_beta": verify_doc["c_beta"],
              **{f"eps_star.{k}": v for k, v in verify_doc["eps_star"].items()}}
    for key, value in values.items():
        assert json.dumps(value) in flat, key
        if value is not None:
            assert re.sub(r"\s+", "", build.fmt(value)) in flat, key


@slow
def test_reproducibility_lists_versions_hash_and_command(report, scenario_file):
    text = report["text"]
    from lrctl.scenario import load

    assert load(scenario_file).digest() in text
    for name in ("lrctl", "numpy", "scipy", "cvxpy", "clarabel", "scs"):
        assert f"<td>{name}</td>" in text
    assert f"lrctl report {scenario_file}" in text


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed")
@slow
def test_headless_chromium_screenshot_is_not_blank(report, tmp_path):
    from PIL import Image

    png = tmp_path / "shot.png"
    subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                    "--no-first-run", "--disable-background-networking", "--disable-component-update",
                    "--disable-sync", f"--user-data-dir={tmp_path / 'profile'}", f"--screenshot={png}",
                    "--window-size=1200,1600", report["html"].resolve().as_uri()],
                   capture_output=True, timeout=120, check=False)
    assert png.exists(), "chromium wrote no screenshot"
    image = Image.open(png).convert("L")
    histogram = image.histogram()
    dark = sum(histogram[:200]) / (image.width * image.height)
    assert len([n for n in histogram if n]) > 10 and dark > 0.01


# --------------------------------------------------------------------------- rendering


@pytest.fixture(scope="session")
def short_html(short_data):
    return build.render_html(short_data, generated="2001-01-01 00:00:00 UTC")


@slow
def test_two_renders_differ_only_in_the_timestamp_line(short_data, short_html):
    first = short_html.splitlines()
    second = build.render_html(short_data, generated="2002-02-02 00:00:00 UTC").splitlines()
    assert len(first) == len(second)
    diff = [(a, b) for a, b in zip(first, second) if a != b]
    assert len(diff) == 1 and "Generated 2001" in diff[0][0] and "Generated 2002" in diff[0][1]


@slow
def test_without_empirical_the_sweep_is_said_to_be_missing(short_html):
    html = short_html
    assert "not run (--no-empirical)" in html
    assert 'id="fig-eps-sweep"' not in html and "The ε sweep was not run" in html


@slow
def test_without_weasyprint_the_html_is_written_and_the_error_is_a_config_error(
        short_data, tmp_path, monkeypatch):
    def missing():
        raise OSError("cannot load library 'libpango-1.0-0'")

    monkeypatch.setattr(build, "load_weasyprint", missing)
    monkeypatch.setattr(build, "render_html", lambda data: "<html>new</html>")
    with pytest.raises(ConfigError) as err:
        build.write_report(short_data, tmp_path, formats=["pdf"])
    message = str(err.value)
    assert message.startswith("--format: pdf output needs WeasyPrint, which cannot load: cannot load library")
    assert str(tmp_path / "paper.html") in message and "\n" not in message
    assert (tmp_path / "paper.html").read_text() == "<html>new</html>"
    assert not (tmp_path / "paper.pdf").exists()


@slow
def test_cli_exits_2_with_one_line_when_weasyprint_cannot_load(short_data, tmp_path, monkeypatch, capsys):
    from lrctl import cli

    def missing():
        raise ImportError("No module named 'weasyprint'")

    monkeypatch.setattr(build, "load_weasyprint", missing)
    monkeypatch.setattr(build, "gather", lambda *a, **k: short_data)
    monkeypatch.setattr(build, "render_html", lambda data: "<html>new</html>")
    code = cli.main(["report", "--out", str(tmp_path), "--no-empirical"])
    err = capsys.readouterr().err
    assert code == 2
    lines = [line for line in err.splitlines() if line.startswith("lrctl:")]
    assert len(lines) == 1 and "WeasyPrint" in lines[0] and "Traceback" not in err
    assert (tmp_path / "paper.html").exists()


@slow
def test_an_existing_report_survives_a_failed_render(short_data, tmp_path, monkeypatch):
    old_html, old_pdf = tmp_path / "paper.html", tmp_path / "paper.pdf"
    old_html.write_text("old html")
    old_pdf.write_bytes(b"old pdf")

    def broken(html, weasyprint):
        raise RuntimeError("layout failed")

    monkeypatch.setattr(build, "render_html", lambda data: "<html>new</html>")
    monkeypatch.setattr(build, "render_pdf", broken)
    with pytest.raises(RuntimeError):
        build.write_report(short_data, tmp_path, formats=["html", "pdf"])
    assert old_html.read_text() == "old html" and old_pdf.read_bytes() == b"old pdf"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["paper.html", "paper.pdf"]


# --------------------------------------------------------------------------- helpers


@pytest.mark.parametrize("value, unit, text", [
    (2861.102588643905, "", "2861"), (0.0002524038372630935, "", "0.0002524"),
    (2.997e5, "1/s²", "2.997×10⁵ 1/s²"), (8.147e-13, "1/s", "8.147×10⁻¹³ 1/s"),
    (None, "s", "n/a"), (0.01, "s", "0.01 s"), (True, "", "yes"), (-2.0, "-", "-2"),
])
def test_fmt(value, unit, text):
    assert build.fmt(value, unit) == text


def test_report_stem_is_a_safe_file_name():
    assert build.report_stem("paper") == "paper"
    assert build.report_stem("../../etc/passwd") == "%2E.%2F..%2Fetc%2Fpasswd"
    assert build.report_stem("<>") == "%3C%3E"


def test_fit_slope_uses_the_small_eps_half_of_the_finite_runs():
    rows = [{"eps": e, "ok": True, "errors": {"x": 0.8 * e}} for e in (0.001, 0.002, 0.004, 0.008)]
    rows.append({"eps": 0.016, "ok": False, "errors": None})
    fit = build.fit_slope(rows)
    assert fit["eps"] == [0.001, 0.002]
    assert fit["slope"] == pytest.approx(1.0)
    assert build.fit_slope(rows[:1]) is None


def test_disturbance_formula(default_sc):
    assert build.disturbance_formula(default_sc.disturbance.x) == "sin(2 t)"
    sc = default_sc.replace(**{"disturbance.beta": [
        {"amplitude": 0.5, "omega": 4.0, "phase": -1.0, "offset": 0.2}]})
    assert build.disturbance_formula(sc.disturbance.beta) == "0.5 sin(4 t - 1) + 0.2"
