"""``lrctl simulate`` progress: a bar on a terminal's stderr for a long run, none with
``--json``, none when stderr is not a terminal.

stderr is a pseudo-terminal (``pty``), stdout a pipe, as in ``lrctl simulate --json | jq``
typed at a terminal. ε = 10⁻⁴ integrates for a few seconds, longer than the bar's delay.
"""

from __future__ import annotations

import os
import pty
import subprocess

import pytest

from conftest import LRCTL

pytestmark = pytest.mark.slow


def _simulate_on_a_terminal(tmp_path, *extra, eps="1e-4"):
    leader, follower = pty.openpty()
    try:
        proc = subprocess.Popen([*LRCTL, "simulate", "--eps", eps, "--no-plots",
                                 "--out", str(tmp_path / "out"), *extra],
                                stdout=subprocess.PIPE, stderr=follower, stdin=subprocess.DEVNULL)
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


def test_a_long_run_shows_progress_on_a_terminal(tmp_path):
    code, _, stderr = _simulate_on_a_terminal(tmp_path)
    assert code == 0, stderr
    assert "simulate  [" in stderr and "/1000" in stderr, stderr[:2000]


def test_json_shows_no_progress_even_on_a_terminal(tmp_path):
    code, stdout, stderr = _simulate_on_a_terminal(tmp_path, "--json")
    assert code == 0, stderr
    assert '"schema_version"' in stdout
    assert "/1000" not in stderr and "[#" not in stderr, stderr[:2000]


def test_a_short_run_shows_no_bar_on_a_terminal(tmp_path):
    code, _, stderr = _simulate_on_a_terminal(tmp_path, eps="0.01")
    assert code == 0, stderr
    assert "/1000" not in stderr, stderr[:2000]
