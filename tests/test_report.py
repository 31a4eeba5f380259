"""`lrctl report`: one self-contained HTML file and the same report as PDF.

One report is built per session, through the CLI, for the default scenario with a reduced
eps grid (so the empirical bracket and the sweep are in it, at a fraction of the cost) and
a scenario name with markup in it (so the escaping is tested on the real thing). The
numbers it must show are taken from `lrctl verify --empirical --json` on the same file.
Both commands run in this process (:func:`_lrctl`), so they read one certificate of the file
(conftest.verified) instead of computing it twice: the tests compare what the report shows
with what verify prints of the same certificate.
A second, short scenario is gathered in-process for the tests of rendering alone.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import re
import shutil
import subprocess
import sys
from html.parser import HTMLParser

import numpy as np
import pytest
from markupsafe import escape

import lrctl
from lrctl.cli import main
from lrctl.exceptions import ConfigError
from lrctl.reporting import build, presentation
from lrctl.scenario import dumps
from lrctl.stability.hypotheses import Check, saturation_checks

from conftest import MARKUP_NAME, recorded_fast_filter

slow = pytest.mark.slow

NAME = MARKUP_NAME
KINDS = ("default", "certifiable")
SECTIONS = ("summary", "contents", "scenario", "model", "certificate", "figures", "carrier", "errata",
            "reproducibility")
FIGURES = ("fig-bracket", "fig-reference", "fig-tracking-ehgo", "fig-tracking-nominal",
           "fig-estimation", "fig-lyapunov", "fig-sketch", "fig-eps-sweep", "fig-poles", "fig-carrier")
VOID = {"meta", "br", "col", "img", "hr", "link", "input", "source", "wbr"}
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
#: ASCII spellings of math that must never reach the reader (the issue's list and kin).
ASCII_MATH = ("eps^", "beta~", "^c", "_hat", "-hat", "Omega_", "eps_bar", "A^T", "^-1", "^2",
              "<=", ">=", "lambda_", "sqrt(", "x~", "pi/2")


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
def scenario_files(tmp_path_factory, reduced_grid_scenarios):
    """The default scenario (reduced eps grid, a name with markup in it) and certifiable.toml
    (reduced grid), as files (conftest.reduced_grid_scenarios)."""
    folder = tmp_path_factory.mktemp("report-scenario")
    paths = {}
    for kind, sc in reduced_grid_scenarios.items():
        paths[kind] = folder / f"{kind}.toml"
        paths[kind].write_text(dumps(sc), encoding="utf-8")
    return paths


@pytest.fixture(scope="session", params=KINDS)
def kind(request):
    return request.param


@pytest.fixture(scope="session")
def scenario_file(scenario_files, kind):
    return scenario_files[kind]


def _lrctl(verified, *args, certified=None):
    """``lrctl ARGS`` in this process (exit code, stdout, stderr), with ``sys.argv`` as the
    console script has it (the report quotes its command line). The certificates verify and
    the report compute are the run's shared ones (conftest.verified); with ``certified``
    (conftest.filter_certified) the eps-scaled filter's certificate is its recorded one."""
    args = [str(a) for a in args]
    out, err = io.StringIO(), io.StringIO()
    recorded = recorded_fast_filter(certified) if certified else contextlib.nullcontext()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), recorded:
        mp.setattr(lrctl, "verify", verified)  # what the CLI's verify calls
        mp.setattr(build, "verify", verified)  # what the report's gather calls
        mp.setattr(sys, "argv", ["lrctl", *args])
        code = main(args)
    return code, out.getvalue(), err.getvalue()


_REPORTS = {}


@pytest.fixture(scope="session")
def report(tmp_path_factory, scenario_file, kind, verified, filter_certified):
    """``lrctl report SCENARIO --out DIR`` (html and pdf, --empirical by default), with the
    recorded eps-scaled filter's certificate (conftest.filter_certified)."""
    if kind not in _REPORTS:
        out = tmp_path_factory.mktemp(f"report-{kind}")
        code, stdout, stderr = _lrctl(verified, "report", scenario_file, "--out", out,
                                      certified=filter_certified)
        assert code == 0, stderr
        html = sorted(out.glob("*.html"))
        pdf = sorted(out.glob("*.pdf"))
        assert len(html) == 1 and len(pdf) == 1, list(out.iterdir())
        assert f"wrote {html[0]}" in stdout and f"wrote {pdf[0]}" in stdout
        _REPORTS[kind] = {"html": html[0], "pdf": pdf[0], "kind": kind, "stderr": stderr,
                          "text": html[0].read_text(encoding="utf-8")}
    return _REPORTS[kind]


_VERIFY = {}


@pytest.fixture(scope="session")
def verify_doc(scenario_file, kind, verified):
    """What `lrctl verify --empirical --json` prints for the same scenario."""
    if kind not in _VERIFY:
        code, stdout, stderr = _lrctl(verified, "verify", scenario_file, "--empirical", "--json")
        assert code in (0, 1), stderr
        _VERIFY[kind] = json.loads(stdout)
    return _VERIFY[kind]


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
def short_data(default_sc, filter_certified):
    """A 3 s run of the default scenario gathered in-process without --empirical, with the
    recorded eps-scaled filter's certificate (conftest.filter_certified: the default's)."""
    sc = default_sc.replace(**{"simulation.t_final": 3.0})
    with recorded_fast_filter(filter_certified) as calls:
        data = build.gather(sc, empirical=False, command_line="lrctl report short.toml")
    assert len(calls) == 1  # one certificate per report
    return data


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
    if report["kind"] == "default":
        assert "paper &lt;script&gt;alert(1)&lt;/script&gt;" in text
        # The file name is made safe too.
        assert report["html"].name == build.report_stem(NAME) + ".html" and "<" not in report["html"].name


@slow
def test_numbered_sections_figures_and_tables_with_a_linked_contents(report, outline):
    text = report["text"]
    for number, (key, title) in enumerate(build.SECTIONS, start=1):
        assert f'<h2 id="{key}-title">{number}. {escape(title)}</h2>' in text
        assert f'<a href="#{key}-title">{number}. {escape(title)}</a>' in text
    numbers = [int(n) for n in re.findall(r"<strong>Figure (\d+)\.</strong>", text)]
    assert numbers == list(range(1, len(FIGURES) + 1))
    tables = [int(n) for n in re.findall(r"<strong>Table (\d+)\.</strong>", text)]
    assert tables == list(range(1, len(tables) + 1)) and len(tables) >= 10
    # Every internal link points at an id of the document.
    targets = {v[1:] for k, v in outline.attributes if k == "href" and v.startswith("#")}
    ids = set(outline.ids) | set(re.findall(r'\bid="([^"]+)"', text))
    assert targets <= ids, targets - ids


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
    fields = [f.name for f in dataclasses.fields(Check)]
    views = presentation.present_checks([Check(**{k: c[k] for k in fields}) for c in verify_doc["checks"]])
    for view in views:
        row = re.search(rf'<tr id="check-{view.number}">(.*?)</tr>', text, re.S).group(1)
        assert str(view.title) in row and view.value in row and view.threshold in row
        assert row.endswith(f'<td class="{"pass" if view.passed else "fail"}">'
                            f'{"pass" if view.passed else "fail"}</td>')


@slow
def test_counts_agree_with_verify(report, verify_doc):
    """The summary, the certificate section and `lrctl verify --empirical` count the same."""
    passed = sum(c["passed"] for c in verify_doc["checks"])
    total = len(verify_doc["checks"])
    text = report["text"]
    assert text.count(f"{passed} of {total} checks passed") == 2
    assert len(re.findall(r'<tr id="check-\d+">', text)) == total
    assert ("Certified for the paper’s comparison system" in text) == verify_doc["passed"]
    # The verdict's sentence says which sampled constants it rests on, as verify does.
    sampled = verify_doc["provenance"]["sampled_in_verdict"]
    if verify_doc["passed"] and sampled:
        assert f"with {len(sampled)} sampled constant" in text
        assert all(str(escape(presentation.typeset(name))) in text for name in sampled)
    elif verify_doc["passed"]:
        assert "with no sampled constant in its verdict" in text


@slow
def test_every_check_has_a_human_title_in_the_presentation_map(verify_doc):
    """A check lrctl.stability adds must get a title, a relation and a unit here (keyed on
    its id, so a reworded name changes nothing)."""
    unknown = [c["id"] for c in verify_doc["checks"] if c["id"] not in presentation.CHECKS]
    assert unknown == []
    for caveat in verify_doc["caveats"]:
        assert presentation.caveat_title(caveat["name"]) != presentation.typeset(caveat["name"])


@slow
def test_the_empirical_bracket_and_the_sweep_are_in_it(report, verify_doc):
    text = report["text"]
    assert "Empirical bracket" in text
    assert verify_doc["empirical"] is not None
    labels = [f["label"] for f in verify_doc["empirical"]["held"]]
    assert labels[:2] == ["Omega_e", "Omega_beta"]
    for label in labels:   # one column per factor of Omega the runs were held to
        assert f"<th>max {presentation.typeset(label)} / level</th>" in text
    for run in verify_doc["empirical"]["runs"]:
        assert build.fmt(run["eps"], "s") in text
        assert all(build.fmt(run["used"][label]) in text for label in labels if run["used"][label] is not None)
    if verify_doc["eps_star"]["empirical"] is not None:
        assert f"simulated ε* (empirical)</span><span class=\"value\">{build.fmt(verify_doc['eps_star']['empirical'], 's')}" in text
    assert "least-squares fit on the x<sub>P</sub> error" in text


@slow
def test_captions_name_only_marks_their_figures_draw(report):
    """Every mark a caption names (the eps* values at least) is an artist of its figure,
    drawn with the SVG id <figure>-mark-<name>, even when its value is 0."""
    named = 0
    for key, body in re.findall(r'<figure id="([^"]+)">(.*?)</figure>', report["text"], re.S):
        svg, _, caption = body.partition("<figcaption>")
        for mark in re.findall(r'data-mark="([^"]+)"', caption):
            named += 1
            assert f'id="{key}-mark-{mark}"' in svg, (key, mark)
    assert named >= 7  # khalil, lmi, eps in the bracket and the sweep, and empirical


@slow
def test_every_leaf_has_the_source_its_scenario_declares(report, scenario_file, kind):
    import dataclasses

    from lrctl.scenario import default_scenario, field_table, load

    defaults = {path: value for path, value, *_ in field_table(default_scenario())}
    rows = dict(re.findall(r'<tr data-path="([^"]+)" data-source="(\w+)"', report["text"]))
    leaves = list(field_table(load(scenario_file)))
    assert set(rows) == {str(escape(path)) for path, *_ in leaves}
    for path, value, _, _, toolbox in leaves:
        declared = "toolbox" if toolbox else "paper"
        expected = declared if defaults.get(path, dataclasses.MISSING) == value else "scenario"
        assert rows[str(escape(path))] == expected, path
    if kind == "default":
        for path, source in rows.items():
            paper = path.startswith(("reference.", "disturbance.")) or path == "simulation.initial_state.q1"
            assert (source == "paper") == paper, path
        assert any(p.startswith("reference.segments[1].") for p in rows)
        assert any(p.startswith("disturbance.beta[0].") for p in rows)


@slow
def test_pdf_has_pages_bookmarks_and_the_values_verify_prints(report, pdf_text, verify_doc):
    from pypdf import PdfReader

    pages, text = pdf_text
    assert pages >= 5
    flat = re.sub(r"\s+", "", text)
    values = {"c_e": verify_doc["c_e"], "c_beta": verify_doc["c_beta"],
              **{f"eps_star.{k}": v for k, v in verify_doc["eps_star"].items()}}
    for key, value in values.items():
        assert json.dumps(value) in flat, key
        if value is not None:
            assert re.sub(r"\s+", "", build.fmt(value)) in flat, key

    def titles(outline):
        for item in outline:
            yield from titles(item) if isinstance(item, list) else [item.title]

    marks = list(titles(PdfReader(report["pdf"]).outline))
    for number, (_, title) in enumerate(build.SECTIONS, start=1):
        assert f"{number}. {title}" in marks


@slow
def test_pdf_text_has_no_ascii_math(pdf_text):
    _, text = pdf_text
    found = {token: text[max(0, i - 40): i + 40] for token in ASCII_MATH if (i := text.find(token)) >= 0}
    assert found == {}


@slow
def test_pdf_breaks_no_word_in_the_middle(report, outline, pdf_text):
    """Every word of the PDF's text is a word of the HTML: a word split across lines (an
    identifier wrapped mid-name, "Assumpti" + "on") would be two words the HTML lacks."""
    _, text = pdf_text
    words = re.compile(r"[A-Za-z]{4,}")
    # Text split at every tag, and joined across inline tags (u<sub>1</sub> reads "u1").
    html_words = set(words.findall(" ".join(outline.text))) | set(words.findall("".join(outline.text)))
    html_words |= {"stability", "report", "page"}
    broken = sorted(set(words.findall(text)) - html_words)
    assert broken == []


@slow
def test_reproducibility_lists_versions_hash_and_command(report, scenario_file):
    text = report["text"]
    from lrctl.scenario import load

    assert load(scenario_file).digest() in text
    for name in ("lrctl", "numpy", "scipy", "cvxpy", "clarabel", "scs"):
        assert f"<td>{name}</td>" in text
    assert f"lrctl report {scenario_file}".replace("/", "/<wbr>") in text


def _chromium(page, tmp_path, *args, width=1200, height=1600):
    """Headless Chromium on ``page`` (a file) with ``args``; its stdout."""
    profile = tmp_path / f"profile-{page.stem}"
    proc = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                           "--no-first-run", "--disable-background-networking",
                           "--disable-component-update", "--disable-sync", f"--user-data-dir={profile}",
                           f"--window-size={width},{height}", *args, page.resolve().as_uri()],
                          capture_output=True, text=True, timeout=120, check=False)
    return proc.stdout


#: Shown alone, each of these must render as something: the summary, a figure, the checks.
SHOTS = {"summary": ("section", "summary"), "figure": ("figure", "fig-tracking-ehgo"),
         "checks": ("table", "checks")}
#: A probe the test adds to a copy of the report (the report itself has no script): it
#: lists every element whose right edge passes the viewport's.
OVERFLOW_PROBE = """<script>
window.addEventListener("load", function () {
  var width = document.documentElement.clientWidth, wide = [];
  document.querySelectorAll("body *").forEach(function (el) {
    var box = el.getBoundingClientRect();
    if (box.width > 0 && box.right > width + 1 && !el.closest("svg"))
      wide.push(el.tagName + "#" + el.id + " right=" + Math.round(box.right));
  });
  var out = document.createElement("pre");
  out.id = "overflow-probe";
  out.textContent = JSON.stringify({width: width, scroll: document.documentElement.scrollWidth, wide: wide});
  document.body.appendChild(out);
});
</script></body>"""


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed")
@slow
@pytest.mark.parametrize("part", SHOTS)
def test_headless_chromium_shows_each_part(report, tmp_path, part):
    """A screenshot of the summary, a figure and the certificate table, each alone on a
    page with the report's own stylesheet: not blank."""
    from PIL import Image

    tag, ident = SHOTS[part]
    text = report["text"]
    fragment = re.search(rf'<{tag} id="{ident}"[^>]*>.*?</{tag}>', text, re.S).group(0)
    page = tmp_path / f"{part}.html"
    page.write_text(text.partition("<body>")[0] + f"<body>{fragment}</body></html>", encoding="utf-8")
    png = tmp_path / f"{part}.png"
    _chromium(page, tmp_path, f"--screenshot={png}", height=1200)
    assert png.exists(), "chromium wrote no screenshot"
    image = Image.open(png).convert("L")
    histogram = image.histogram()
    dark = sum(histogram[:200]) / (image.width * image.height)
    assert len([n for n in histogram if n]) > 10 and dark > 0.01, (part, dark)


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed")
@slow
@pytest.mark.parametrize("width", [1200, 800])
def test_headless_chromium_has_no_horizontal_overflow(report, tmp_path, width):
    page = tmp_path / "probe.html"
    page.write_text(report["text"].replace("</body>", OVERFLOW_PROBE, 1), encoding="utf-8")
    dom = _chromium(page, tmp_path, "--dump-dom", width=width)
    probe = re.search(r'<pre id="overflow-probe">(.*?)</pre>', dom, re.S)
    assert probe, "the probe did not run"
    result = json.loads(probe.group(1).replace("&quot;", '"'))
    assert result["scroll"] <= result["width"] and result["wide"] == [], result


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
def test_the_exact_values_are_the_documents(short_data):
    """Each key of the "exactly as verify --json prints" table reads the attribute that the
    JSON document holds under that key."""
    cert = short_data.certificate
    doc = cert.to_json()
    for key, value in build.EXACT_VALUES:
        expected = doc
        for part in key.split("."):
            expected = expected[part]
        assert build.exact(value(cert)) == json.dumps(expected), key


def test_a_missing_attribute_of_the_certificate_fails_the_render(short_data):
    """The template reads the typed Certificate: a field it needs that is gone is an error,
    never a blank."""
    import dataclasses
    from types import SimpleNamespace

    from jinja2 import UndefinedError

    cert = short_data.certificate
    lyapunov = SimpleNamespace(P_e=cert.lyapunov.P_e, P_beta=cert.lyapunov.P_beta)  # no observer
    broken = dataclasses.replace(short_data, certificate=dataclasses.replace(cert, lyapunov=lyapunov))
    with pytest.raises(UndefinedError, match="observer"):
        build.render_html(broken)


def test_a_failed_check_reads_its_reason_from_its_cause(short_data):
    """A clip level below what the proof needs (the default's e1 bound with its level set
    under the supremum) says which level the proof needs: the numbers come from the check's
    cause, the same as the domain's bound."""
    (ok,) = [b for b in short_data.certificate.domain.saturation if b.name == "e1"]
    bound = dataclasses.replace(ok, level=0.5 * ok.sup)
    (check,) = saturation_checks([bound])
    assert not check.passed and check.cause["suggested"] == bound.suggested
    (view,) = presentation.present_checks([check])
    assert check.cause["required"] == bound.sup
    assert (f"the proof needs a level of at least {presentation.fmt(bound.sup, 'm, rad')} "
            f"(suggested {presentation.fmt(bound.suggested, 'm, rad')})") in str(view.reason)
    assert str(view.note) == ""  # the reason says it; the ASCII note is not repeated


def test_the_carrier_section_shows_the_designs_side_by_side(short_data, short_html, filter_certified):
    from lrctl.reporting.carrier import compare, runs_needed
    from lrctl.stability.carrier import filter_lag, lag_bandwidth

    c, fmt = short_data.carrier, presentation.fmt
    scenario_runs = c.case("scenario")
    assert [r.design for r in scenario_runs] == list(c.designs)
    # The paper row is the report's own ehgo run (the scenario flies the paper's design).
    assert scenario_runs[0].errors["x"] == short_data.ehgo.errors["x"].max_after_settle
    assert c.hover_eps == [short_data.scenario.observer.eps, short_data.scenario.observer.eps / 2]
    assert c.lag.room == pytest.approx(0.75 * short_data.certificate.delta)
    assert c.lag.needed == lag_bandwidth(c.lag.rate_sampled, c.lag.room)
    assert c.lag.rate_bound >= c.lag.rate_sampled  # verify's bound is above the sample
    assert all((sampled, bound) == (filter_lag(c.lag.rate_sampled, w), filter_lag(c.lag.rate_bound, w))
               for _, _, w, sampled, bound in c.lag.lags)
    assert c.lag.lags[-1][2] == c.ratio / c.lag.eps  # the eps-scaled filter at the scenario's eps
    section = short_html[short_html.index('<section id="carrier">'):]
    section = section[:section.index("</section>")]
    assert 'id="fig-carrier"' in section and "<svg" in section
    assert section.count("<tr data-design=") == len(c.runs)
    for text in (fmt(c.coupling_ratio), fmt(c.coupling_ratio * 4), fmt(scenario_runs[0].errors["x"], "m", 3),
                 fmt(c.lag.needed, "rad/s", 3), fmt(c.lag.rate_sampled, "rad/s"), fmt(c.lag.rate_bound, "rad/s")):
        assert str(escape(text)) in section, text
    for text in ("filter, ω = c/ε", f"c &gt; {fmt(c.lag.needed * c.lag.eps, digits=3)}"):
        assert text in section, text
    ticks = []
    with recorded_fast_filter(filter_certified):
        again = compare(short_data.scenario, short_data.certificate, tick=lambda: ticks.append(1))
    assert len(ticks) == runs_needed(short_data.scenario) == len(again.runs) + 1  # and the certificate
    assert [r.u2_peak for r in again.runs] == [r.u2_peak for r in c.runs]  # deterministic
    # The report's own ehgo run is the paper row's (reused, not run again); without it the
    # paper row is simulated and equal.
    assert scenario_runs[0].run is short_data.ehgo and again.runs[0].run is not short_data.ehgo


def _carrier_section(html: str) -> str:
    section = html[html.index('<section id="carrier">'):]
    return section[:section.index("</section>")]


def _certificate_rows(section: str) -> dict:
    """``{data-certificate: the row's HTML}`` of the section's table of certificates."""
    return dict(re.findall(r'<tr data-certificate="([^"]+)">(.*?)</tr>', section, flags=re.S))


def test_the_filter_certificate_is_fast_filter_eps_star_on_the_reports_construction(
        filter_certified, verified, default_sc):
    """The report's eps-scaled filter's certificate (conftest.filter_certified) is what its one
    fast_filter_eps_star call returns, made on the report's tight construction and P_beta, for
    the filter at RATIO; on the default scenario it is for the loop as built, with no caveat,
    and its lag bound holds at eps*."""
    from lrctl.reporting.carrier import RATIO, Design, design_scenario

    cert = verified(default_sc)
    scaled, ((args, kwargs, returned),) = filter_certified["scaled"], filter_certified["calls"]
    scenario, construction, P_beta, ratio = args
    assert scenario == design_scenario(default_sc, Design(ratio=RATIO)) and ratio == RATIO and not kwargs
    assert construction is cert.tight and P_beta is cert.lyapunov.P_beta.P
    assert scaled.plant is returned[0] and scaled.lag is returned[1] and not scaled.own
    assert scaled.eps_star == returned[0].lmi.eps_star > 0.0 and scaled.caveats == ()
    assert scaled.lag.holds and scaled.lag.eps_bar == scaled.eps_star
    assert scaled.rate_lag <= scaled.lag.lag and scaled.command_rate.method == "interval"


def _differences(a, b, path: str = "") -> list[str]:
    """Where ``a`` and ``b`` differ: dataclasses field by field, arrays entry by entry
    (exactly), sequences and mappings item by item, anything else by ``==``."""
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        if type(a) is not type(b):
            return [f"{path}: {type(a).__name__} vs {type(b).__name__}"]
        return [d for f in dataclasses.fields(a) for d in _differences(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")]
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return [] if np.array_equal(a, b, equal_nan=True) else [f"{path}: arrays differ"]
    if isinstance(a, (tuple, list)):
        if len(a) != len(b):
            return [f"{path}: {len(a)} vs {len(b)} items"]
        return [d for i, (u, v) in enumerate(zip(a, b)) for d in _differences(u, v, f"{path}[{i}]")]
    if isinstance(a, dict):
        if a.keys() != b.keys():
            return [f"{path}: keys differ"]
        return [d for k in a for d in _differences(a[k], b[k], f"{path}[{k!r}]")]
    return [] if a == b else [f"{path}: {a!r} vs {b!r}"]


class _Asked(Exception):
    """Stops fast_filter_eps_star at its LMI search (:func:`_asked`)."""


def _asked(scenario, construction, P_beta, ratio) -> dict:
    """What ``fast_filter_eps_star(scenario, construction, P_beta, ratio)`` hands its LMI search
    (the system and the search's options, after the lag cap), stopped there: the search and
    what follows it depend on nothing else but ``scenario`` and ``construction.plant``'s
    bounds and weight."""
    from lrctl.stability import fast_filter

    asked = {}

    def stop(system, **options):
        asked.update(system=system, options=options)
        raise _Asked

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(fast_filter, "lmi_eps_star", stop)
        with pytest.raises(_Asked):
            fast_filter.fast_filter_eps_star(scenario, construction, P_beta, ratio)
    return asked


def test_the_report_and_verify_ask_fast_filter_eps_star_the_same(filter_certified, verified, default_sc):
    """The report's call (the default's construction, ``own=False``) and verify's of the
    default flown with the filter at RATIO (its own construction, whose result the report
    shows as ``own=True`` and conftest.filter_certified answers the report's call with) pose the
    same search: the same scenario, ratio and P_beta, the same system (matrices, inputs,
    domain, initial condition, and terms at eps from 1e-9 to 1 times the cap), the same
    search options, and the same bounds and weight. So both compute one certificate, and the
    suite computes it once. Also: the scenario is the one tests/test_fast_filter.py verifies."""
    import test_fast_filter
    from lrctl.reporting.carrier import RATIO

    flown = filter_certified["flown"]
    ((args, _, _),) = filter_certified["calls"]
    scenario, construction, P_beta, ratio = args
    assert dumps(scenario) == dumps(flown.scenario) == dumps(test_fast_filter.SCENARIO)
    assert ratio == RATIO == test_fast_filter.RATIO == flown.scenario.observer.carrier_bandwidth_ratio
    assert np.array_equal(P_beta, flown.lyapunov.P_beta.P)
    # The report's construction is the default's, not the flown scenario's (whose domain
    # checks the filter design's carrier estimate, not the paper's): the same search all the same.
    assert construction is not flown.tight and _differences(construction.domain, flown.tight.domain)
    report, own = _asked(*args), _asked(flown.scenario, flown.tight, flown.lyapunov.P_beta.P, ratio)
    assert report["options"] == own["options"] and report["options"]["eps_hi"] > 0.0
    a, b = report["system"], own["system"]
    for name in ("name", "A_x", "A_f", "constant_inputs", "domain", "initial"):
        assert not _differences(getattr(a, name), getattr(b, name), name)
    for eps in np.geomspace(1e-9, 1.0, 7) * report["options"]["eps_hi"]:
        assert not _differences(a.terms_at(eps), b.terms_at(eps), f"terms at {eps:.3g}")
    assert not _differences(construction.plant.bounds, flown.tight.plant.bounds)
    assert np.array_equal(construction.plant.weight, flown.tight.plant.weight)
    # And the answer the report was given is verify's own.
    assert filter_certified["scaled"].plant is flown.tight.plant and flown.tight.carrier_lag is not None


def test_the_carrier_section_shows_each_designs_certificate(short_data, short_html, filter_certified):
    """The table of certificates: the paper's (its eps*, its caveats: the carrier coupling
    outside), the eps-scaled filter's (the recorded fast_filter_eps_star result: eps*, no
    caveat, the lag bound's parts and what binds), the fixed filters' (not certified, and why);
    no NaN anywhere in the section."""
    from lrctl.reporting.carrier import RATIO

    fmt, cert = presentation.fmt, short_data.certificate
    scaled = filter_certified["scaled"]
    c = short_data.carrier
    assert c.scaled.plant is scaled.plant and c.scaled.ratio == RATIO and not c.scaled.own
    section = _carrier_section(short_html)
    rows = _certificate_rows(section)
    assert set(rows) == {"paper", "scaled", *(label for d, label, *_ in c.lag.lags if d.omega is not None)}
    paper = rows["paper"]
    assert fmt(cert.eps_star.lmi, "s") in paper and "comparison system" in paper
    assert f"{len(cert.caveats)}: " in paper and cert.caveats  # the paper's design has caveats
    assert any("beta_measurement" in c.name for c in cert.caveats)  # the carrier coupling
    assert fmt(scaled.eps_star, "s") in rows["scaled"] and "the loop as built" in rows["scaled"]
    assert rows["scaled"].rstrip().endswith("<td>none</td>")
    for d, label, w, sampled, bound in c.lag.lags:
        if d.omega is None:
            continue
        if bound >= c.lag.room:   # the lag with the proven sup |beta^c'| leaves no room
            assert c.fixed_verdict(d, bound) == "excluded" and "not certified" in rows[label]
            assert str(escape(fmt(bound, "rad", 3))) in rows[label]
        else:                     # room is left: the report points at verify for it
            assert c.fixed_verdict(d, bound) == "not computed" and "not computed in this report" in rows[label]
    # on the default, with the proven sup |beta^c'| (5.53 rad/s), the slowest fixed filter is
    # excluded and the fastest (200 rad/s: lag 0.055 against 0.075) is not
    verdicts = {c.fixed_verdict(d, bound) for d, _, _, _, bound in c.lag.lags if d.omega is not None}
    assert verdicts == {"excluded", "not computed"}
    lag = scaled.lag
    for value in (lag.initial, lag.lag, lag.nu, lag.total, lag.room):
        assert fmt(value, "rad", 3) in section
    assert f"every ε ≤ {fmt(scaled.eps_star, 's')} for the loop as built, with no caveat" in section
    assert ("The lag bound ends" in section) == c.scaled.lag_binds
    assert fmt(scaled.command_rate.bound, "rad/s") in section
    assert not re.search(r"\bnan\b", section, flags=re.I)


def test_a_ratio_scenario_reports_its_own_filter_certificate(short_data, filter_certified):
    """A scenario that flies the filter at omega = c/eps: the section's certificate is the
    report's own (verify's, in certificate.tight), not a second computation (fast_filter_eps_star
    is not called); its c is compared beside RATIO's in the runs. The certificate here is the
    default's with the recorded filter certificate put in, as verify puts it."""
    from lrctl.reporting import carrier as rc

    sc = short_data.scenario.replace(**{"observer.carrier": "filter", "observer.carrier_bandwidth_ratio": 0.5})
    scaled = filter_certified["scaled"]
    tight = dataclasses.replace(short_data.certificate.tight, plant=scaled.plant, carrier_lag=scaled.lag)
    cert = dataclasses.replace(short_data.certificate, tight=tight)
    with recorded_fast_filter(filter_certified) as calls:
        carrier = rc.compare(sc, cert)
    assert calls == []
    assert carrier.scaled.own and carrier.scaled.plant is scaled.plant and carrier.scaled.ratio == 0.5
    assert carrier.ratio == 0.5 and carrier.designs[-2:] == (rc.Design(ratio=0.5), rc.Design(ratio=rc.RATIO))
    html = build.render_html(dataclasses.replace(short_data, scenario=sc, certificate=cert, carrier=carrier),
                             generated="x")
    section = _carrier_section(html)
    assert "this scenario flies the command filter at ω = 0.5/ε = 50 rad/s" in section
    assert section.count('data-design="filter, ω = 0.5/ε = 50 rad/s"') == 2  # the scenario and the hover at eps
    assert 'data-design="filter, ω = 0.5/ε = 100 rad/s"' in section  # the hover at eps/2
    u2 = [peak for _, peak in carrier.scaled_hover_u2]
    assert len(u2) == 2 and str(escape(presentation.fmt(u2[1], "N m", 3))) in section
    assert "at c = 0.5, ε &lt;" in section and "is this report’s own certificate" in section
    rows = _certificate_rows(section)
    assert "not computed in this report" in rows["paper"]
    assert presentation.fmt(scaled.eps_star, "s") in rows["scaled"]
    assert "does not follow" not in section


def test_a_filter_certificate_that_certifies_nothing_says_so_and_why(short_data, filter_certified):
    """No eps certified: the row says "0 (none certified)" and "not certified", the text gives
    the LMI's reason, and no number of the empty certificate is rendered as if it held."""
    from lrctl.reporting.carrier import ScaledCertificate

    scaled = filter_certified["scaled"]
    reason = "not certified: the filter's lag bound exceeds delta - delta_b at every eps"
    lmi = dataclasses.replace(scaled.plant.lmi, eps_star=0.0, feasible=False, reason=reason)
    failed = ScaledCertificate(scaled.ratio, dataclasses.replace(scaled.plant, lmi=lmi), scaled.lag, own=False)
    carrier = dataclasses.replace(short_data.carrier, scaled=failed)
    html = build.render_html(dataclasses.replace(short_data, carrier=carrier), generated="x")
    section = _carrier_section(html)
    row = _certificate_rows(section)["scaled"]
    assert "0 (none certified)" in row and "not certified" in row
    assert "not certified: " + presentation.typeset(reason) in section
    assert "for the loop as built, with" not in section
    assert not re.search(r"\bnan\b", section, flags=re.I)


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
    (2.997e5, "1/s^2", "2.997×10⁵ s⁻²"), (8.147e-13, "1/s", "8.147×10⁻¹³ s⁻¹"),
    (None, "s", "n/a"), (0.01, "s", "0.01 s"), (True, "", "yes"), (-2.0, "-", "−2"),
    (0.03, "kg m^2", "0.03 kg·m²"), (1.0, "m/s^2, m/s^2, rad/s^2", "1 m/s², m/s², rad/s²"),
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
    assert build.disturbance_formula(sc.disturbance.beta) == "0.5 sin(4 t − 1) + 0.2"


@pytest.mark.parametrize("ascii_text, html", [
    ("beta~1", "β̃<sub>1</sub>"), ("eps^-1", "ε<sup>−1</sup>"), ("Omega_e", "Ω<sub>e</sub>"),
    ("beta^c''", "β<sup>c</sup>″"), ("beta^c-hat", "β̂<sup>c</sup>"), ("e_beta-hat", "ê<sub>β</sub>"),
    ("P A + A^T P = -I", "P A + Aᵀ P = −I"), ("eps_bar", "ε̄"), ("x~2 (beta~2_beta)", "x̃<sub>2</sub> (β̃<sub>2,β</sub>)"),
    ("sup u1^c <= 3", "sup u<sub>1</sub><sup>c</sup> ≤ 3"), ("c_e = 5.33463e+09", "c<sub>e</sub> = 5.335×10⁹"),
    ("sqrt(1+L^2)/lambda_min(M)", "√(1+L<sup>2</sup>)/λ<sub>min</sub>(M)"), ("(ell delta)^2", "(ℓ δ)<sup>2</sup>"), ("a < b & c", "a &lt; b &amp; c"),
])
def test_typeset(ascii_text, html):
    assert str(presentation.typeset(ascii_text)) == html


def test_typeset_leaves_no_ascii_math_in_the_certificates_own_words(default_sc, verified):
    """Every string of a real certificate document, typeset, is free of the ASCII tokens (the
    default's certificate, computed once per run: conftest.verified)."""
    doc = verified(default_sc).to_json()
    strings = [c[k] for c in doc["checks"] for k in ("name", "note", "method")]
    strings += [c["detail"] for c in doc["caveats"]]
    strings += [t["formula"] for t in doc["comparison_system"]["terms"]]
    strings += [t["reason"] for t in doc["comparison_system"]["excluded"]]
    for text in strings:
        html = str(presentation.typeset(text))
        assert not [t for t in ASCII_MATH if t.replace("<", "&lt;").replace(">", "&gt;") in html], text


def test_joint_certificate_and_peaking_interval_are_reported(short_data, short_html):
    """The default's joint certificate reaches a larger delta and its carrier error peaks: the
    report says both, with the certificate's numbers."""
    cert = short_data.certificate
    assert cert.joint_certifies_larger_delta and cert.plant.initial.peaking
    assert "The joint (e, β̃) certificate" in short_html
    assert presentation.fmt(cert.joint.delta_max.value, "rad") in short_html
    assert "the rest of the chain runs on the cascade’s domain" in short_html
    assert "Khalil and Praly’s saturation argument" in short_html
    assert presentation.fmt(cert.peaking.eps_max, "s") in short_html
