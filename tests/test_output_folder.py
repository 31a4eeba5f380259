"""The output folder of ``lrctl simulate`` as one set (issue 12 items 12-14).

The mechanism (:class:`lrctl.output.OutputFolder`) is exercised by small writer processes
that commit numbered sets as fast as they can, killed with SIGKILL at random moments or
run four at a time into one folder; then ``lrctl simulate`` itself is killed and run
concurrently. After every kill and every race, the folder must hold exactly one complete
set: every file listed in ``summary.json`` with its hash, nothing else.
"""

from __future__ import annotations

import hashlib
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lrctl.exceptions import ConfigError
from lrctl.output import RUN_FILES, OutputFolder, writable_folder

from conftest import LRCTL, run_lrctl

#: A writer process: commits sets numbered 0, 1, 2, ... into D (argv[1]) until killed or
#: until argv[2] sets are done. Each set is two files of ~1 MB naming the set and the
#: writer, and a manifest summary.json with their hashes, written last.
WRITER = r"""
import hashlib, json, os, sys
from lrctl.output import OutputFolder
target, count = sys.argv[1], int(sys.argv[2])
for n in range(count):
    folder = OutputFolder(target)
    try:
        tag = f"{os.getpid()}-{n}\n".encode()
        hashes = {}
        for name in ("timeseries.csv", "fig2_tracking.png"):
            data = tag * (1_000_000 // len(tag))
            (folder.staging / name).write_bytes(data)
            hashes[name] = hashlib.sha256(data).hexdigest()
        (folder.staging / "summary.json").write_text(json.dumps({"tag": tag.decode(), "sha256": hashes}))
        folder.commit()
    finally:
        folder.abort()
"""


def _writer(target: Path, count: int) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", WRITER, str(target), str(count)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def assert_one_complete_set(folder: Path) -> dict:
    """``folder`` holds summary.json and exactly the files it lists, each with its hash."""
    doc = json.loads((folder / "summary.json").read_text())
    names = {p.name for p in folder.iterdir()}
    assert names == set(doc["sha256"]) | {"summary.json"}, names
    for name, digest in doc["sha256"].items():
        assert hashlib.sha256((folder / name).read_bytes()).hexdigest() == digest, name
    return doc


def leftovers(folder: Path) -> list[str]:
    """What runs left beside ``folder`` other than the lock file."""
    prefix = f".{folder.name}.lrctl-"
    return sorted(p.name for p in folder.parent.iterdir()
                  if p.name.startswith(prefix) and p.name != f"{prefix}lock")


def test_kill_9_leaves_one_complete_set_and_the_next_run_cleans_up(tmp_path):
    target = tmp_path / "D"
    first = _writer(target, 1)
    assert first.wait(timeout=60) == 0, first.stderr.read()
    rng = random.Random(12)
    for attempt in range(12):
        proc = _writer(target, 1000)
        time.sleep(rng.uniform(0.05, 0.6))
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        assert_one_complete_set(target)
    # The next run removes what the killed ones left (staging folders of dead processes).
    done = _writer(target, 1)
    assert done.wait(timeout=60) == 0, done.stderr.read()
    assert_one_complete_set(target)
    assert leftovers(target) == []


def test_concurrent_writers_serialize(tmp_path):
    target = tmp_path / "D"
    procs = [_writer(target, 8) for _ in range(4)]
    for proc in procs:
        assert proc.wait(timeout=120) == 0, proc.stderr.read()
    doc = assert_one_complete_set(target)
    # The set is one writer's: both big files carry the tag of the manifest.
    assert (target / "timeseries.csv").read_bytes().startswith(doc["tag"].encode())
    assert (target / "fig2_tracking.png").read_bytes().startswith(doc["tag"].encode())
    assert leftovers(target) == []


def test_an_interrupted_swap_puts_the_old_set_back(tmp_path):
    """Where the system has no atomic exchange, D is renamed aside first; a kill between the
    two renames leaves no D and an old set, which the next commit restores then replaces."""
    target = tmp_path / "D"
    target.mkdir()
    (target / "summary.json").write_text("{}")
    old = tmp_path / ".D.lrctl-old-99999999"
    target.rename(old)
    folder = OutputFolder(target)
    (folder.staging / "summary.json").write_text('{"new": 1}')
    folder.commit()
    assert json.loads((target / "summary.json").read_text()) == {"new": 1}
    assert not old.exists()


def test_abort_leaves_the_old_set(tmp_path):
    target = tmp_path / "D"
    target.mkdir()
    (target / "timeseries.csv").write_text("old\n")
    folder = OutputFolder(target)
    (folder.staging / "timeseries.csv").write_text("new\n")
    folder.abort()
    assert (target / "timeseries.csv").read_text() == "old\n"
    assert leftovers(target) == []


def test_a_folder_with_foreign_files_is_refused(tmp_path):
    target = tmp_path / "D"
    target.mkdir()
    (target / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError) as err:
        OutputFolder(target)
    assert err.value.field == "--out" and "notes.txt" in str(err.value)
    assert (target / "notes.txt").read_text() == "mine"
    assert leftovers(target) == []


@pytest.mark.parametrize("bad", ["", "  "])
def test_empty_out_is_refused(bad):
    """Issue 12 item 11: --out '' wrote into the current folder."""
    with pytest.raises(ConfigError) as err:
        OutputFolder(bad)
    assert "folder name" in str(err.value)
    with pytest.raises(ConfigError):
        writable_folder(bad, "--out")


def test_an_existing_file_is_refused(tmp_path):
    path = tmp_path / "file"
    path.write_text("x")
    with pytest.raises(ConfigError) as err:
        OutputFolder(path)
    assert "existing file" in str(err.value)
    with pytest.raises(ConfigError) as err:
        writable_folder(path, "--out")
    assert "existing file" in str(err.value)


PROBE = r"""
import sys
from lrctl.exceptions import ConfigError
from lrctl.output import writable_folder
failures = 0
for _ in range(int(sys.argv[2])):
    try:
        writable_folder(sys.argv[1], "--out")
    except ConfigError:
        failures += 1
print(failures)
"""


def test_concurrent_write_probes_never_fail(tmp_path):
    """Issue 12 item 13: one fixed probe name gave 44 spurious failures in 40 000 calls of
    two processes checking one folder."""
    procs = [subprocess.Popen([sys.executable, "-c", PROBE, str(tmp_path), "4000"], stdout=subprocess.PIPE,
                              text=True) for _ in range(2)]
    outs = [p.communicate(timeout=120)[0] for p in procs]
    assert [int(o) for o in outs] == [0, 0]
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- lrctl simulate itself

SHORT = ["--t-final", "2", "--settle", "0.5"]


def test_a_run_without_plots_removes_the_earlier_figures(tmp_path):
    """Issue 12 item 12: a --format npz --no-plots run left the previous timeseries.csv and
    figures in place, unlisted."""
    out = tmp_path / "D"
    first = run_lrctl("simulate", *SHORT, "--out", out)
    assert first.returncode == 0, first.stderr
    assert {p.name for p in out.iterdir()} >= {"timeseries.csv", "fig2_tracking.png", "estimation_errors.svg"}
    assert_one_complete_set(out)
    second = run_lrctl("simulate", *SHORT, "--format", "npz", "--no-plots", "--out", out)
    assert second.returncode == 0, second.stderr
    assert {p.name for p in out.iterdir()} == {"timeseries.npz", "summary.json"}
    assert_one_complete_set(out)
    assert leftovers(out) == []
    assert RUN_FILES >= {p.name for p in out.iterdir()}


def test_kill_9_of_simulate_keeps_the_old_set(tmp_path):
    out = tmp_path / "D"
    first = run_lrctl("simulate", *SHORT, "--no-plots", "--out", out)
    assert first.returncode == 0, first.stderr
    before = assert_one_complete_set(out)
    for delay in (0.5, 1.5, 3.0):
        proc = subprocess.Popen([*LRCTL, "simulate", "--out", str(out)], stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        after = assert_one_complete_set(out)
        assert after["t_final"] in (before["t_final"], 10.0)
    final = run_lrctl("simulate", *SHORT, "--no-plots", "--out", out)
    assert final.returncode == 0, final.stderr
    assert_one_complete_set(out)
    assert leftovers(out) == []


def test_concurrent_simulate_runs_into_one_folder(tmp_path):
    """Issue 12 item 12: 2 of 6 concurrent runs mixed the summary of one run with the CSV
    of the other."""
    out = tmp_path / "D"
    runs = [(["--eps", str(eps)], subprocess.Popen([*LRCTL, "simulate", *SHORT, "--no-plots", "--eps", str(eps),
                                                     "--out", str(out)], stdout=subprocess.DEVNULL,
                                                    stderr=subprocess.PIPE, text=True))
            for eps in (0.01, 0.02, 0.03)]
    for _, proc in runs:
        assert proc.wait(timeout=300) == 0, proc.stderr.read()
    doc = assert_one_complete_set(out)
    with open(out / "timeseries.csv") as fh:
        header = fh.readline().strip().split(",")
        first = dict(zip(header, fh.readline().strip().split(",")))
    assert doc["eps"] in (0.01, 0.02, 0.03) and "t" in first
    assert leftovers(out) == []


# --------------------------------------------------------------------------- report names


def test_report_names_keep_the_whole_scenario_name():
    """Issue 12 item 14: a scenario named paper.v2 wrote reports/paper.html."""
    from lrctl.reporting.build import STEM_LIMIT, report_stem

    names = ["paper", "paper.v2", "paper.v2.final", "a b", "a_b", "a%20b", "a/b", "a\\b", "ü", "u",
             ".hidden", "%2Ehidden", "x" * 120, "x" * 119 + "y", "é" * 120, "é" * 119 + "e"]
    stems = [report_stem(n) for n in names]
    assert len(set(stems)) == len(names), stems
    assert report_stem("paper.v2") == "paper.v2"
    for stem in stems:
        assert stem and not stem.startswith(".") and "/" not in stem and "\\" not in stem
        assert len(stem) <= STEM_LIMIT and stem.isascii()


def test_report_of_paper_v2_does_not_overwrite_paper(tmp_path, default_sc, filter_certified, capsys):
    """In this process, so that the carrier section's eps-scaled filter certificate is the
    suite's recorded one (conftest.filter_certified), not a fresh 40 s computation."""
    from lrctl.cli import main
    from lrctl.scenario import dumps

    from conftest import recorded_fast_filter

    path = tmp_path / "v2.toml"
    path.write_text(dumps(default_sc.replace(**{"name": "paper.v2", "simulation.t_final": 2.0,
                                                "simulation.settle_time": 0.5})), encoding="utf-8")
    out = tmp_path / "reports"
    with recorded_fast_filter(filter_certified):
        code = main(["report", str(path), "--format", "html", "--no-empirical", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == ["paper.v2.html"]
