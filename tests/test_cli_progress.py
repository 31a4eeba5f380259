"""``lrctl simulate`` progress: a bar on a terminal's stderr once a run has taken
``PROGRESS_AFTER_S`` (``LRCTL_PROGRESS_AFTER_S=0`` here, so the test does not depend on the
machine's speed), none for a short run at the default delay, none with ``--json``.

stderr is a pseudo-terminal (``pty``), stdout a pipe, as in ``lrctl simulate --json | jq``
typed at a terminal.
"""

from __future__ import annotations

import os
import pty
import subprocess

import pytest

from conftest import LRCTL

pytestmark = pytest.mark.slow


def _simulate_on_a_terminal(tmp_path, *extra, delay=None):
    env = dict(os.environ)
    env.pop("LRCTL_PROGRESS_AFTER_S", None)
    if delay is not None:
        env["LRCTL_PROGRESS_AFTER_S"] = delay
    leader, follower = pty.openpty()
    try:
        proc = subprocess.Popen([*LRCTL, "simulate", "--no-plots", "--out", str(tmp_path / "out"), *extra],
                                stdout=subprocess.PIPE, stderr=follower, stdin=subprocess.DEVNULL, env=env)
        os.close(follower)
        chunks = []
        while True:
            try:
                data = os.read(leader, 4096)
            except OSError:  # EIO: the child closed its end
                break
            if not data:
                break
            chunks.append(data)
        stdout, _ = proc.communicate(timeout=300)
    finally:
        os.close(leader)
    return proc.returncode, stdout.decode(), b"".join(chunks).decode(errors="replace")


def test_a_run_past_the_delay_shows_progress_on_a_terminal(tmp_path):
    code, _, stderr = _simulate_on_a_terminal(tmp_path, delay="0")
    assert code == 0, stderr
    assert "simulate  [" in stderr and "/1000" in stderr, stderr[:2000]


def test_json_shows_no_progress_even_on_a_terminal(tmp_path):
    code, stdout, stderr = _simulate_on_a_terminal(tmp_path, "--json", delay="0")
    assert code == 0, stderr
    assert '"schema_version"' in stdout
    assert "/1000" not in stderr and "[#" not in stderr, stderr[:2000]


def test_a_short_run_shows_no_bar_at_the_default_delay(tmp_path):
    code, _, stderr = _simulate_on_a_terminal(tmp_path)  # 10 s of flight integrate in ~0.05 s
    assert code == 0, stderr
    assert "/1000" not in stderr, stderr[:2000]


def test_a_bad_delay_is_a_config_error(tmp_path):
    env_run = subprocess.run([*LRCTL, "simulate", "--no-plots", "--out", str(tmp_path / "o")],
                             capture_output=True, text=True, timeout=300,
                             env={**os.environ, "LRCTL_PROGRESS_AFTER_S": "soon"})
    assert env_run.returncode == 2
    assert env_run.stderr.strip().splitlines()[-1].startswith("lrctl: error: LRCTL_PROGRESS_AFTER_S: 'soon'")


def test_stage_bars_open_one_bar_per_stage_in_turn(monkeypatch):
    """verify's bars (the cross-term LMI's solves, then the empirical sweep): each stage
    opens its own bar at its first update, with its own length, and the previous stage's bar
    is closed first; the last closes with the call."""
    import lrctl.cli as cli

    events = []

    class Bar:
        def __init__(self, length, label):
            self.label = label
            events.append(("open", label, length))

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            events.append(("close", self.label))

        def update(self, n):
            events.append(("update", self.label, n))

    monkeypatch.setattr(cli, "progress_bar", Bar)
    with cli.stage_bars() as update:
        update("cross-term LMI solves", 40)
        update("cross-term LMI solves", 40)
        update("empirical eps sweep", 8)
    assert events == [("open", "cross-term LMI solves", 40), ("update", "cross-term LMI solves", 1),
                      ("update", "cross-term LMI solves", 1), ("close", "cross-term LMI solves"),
                      ("open", "empirical eps sweep", 8), ("update", "empirical eps sweep", 1),
                      ("close", "empirical eps sweep")]
