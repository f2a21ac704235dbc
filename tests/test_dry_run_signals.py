"""A real ``grindcell dry-run`` process: Ctrl-C runs the safe stop and keeps the outputs; SIGSTOP is a host stall."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from signal_support import as_foreground

from cell.dry_run.log import PHASES, read_log

REPO = Path(__file__).resolve().parents[1]


def _start(out: Path, *extra: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH")) if p))
    argv = [sys.executable, "-m", "cell.cli", "dry-run", "--duration-s", "20", "--out", str(out), *extra]
    return subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=REPO, preexec_fn=as_foreground
    )


def _wait_for_run_phase(proc: subprocess.Popen, timeout_s: float = 60.0) -> bytes:
    """Read the process's stderr until its progress line shows the run phase; return what it read."""
    seen = b""
    deadline = time.monotonic() + timeout_s
    os.set_blocking(proc.stderr.fileno(), False)
    while b"dry run: run" not in seen:
        if time.monotonic() > deadline or proc.poll() is not None:
            proc.kill()
            pytest.fail(f"the dry run never reached its run phase: {seen.decode(errors='replace')}")
        chunk = proc.stderr.read()
        seen += chunk or b""
        time.sleep(0.05)
    os.set_blocking(proc.stderr.fileno(), True)
    return seen


def _finish(proc: subprocess.Popen, seen: bytes) -> tuple[int, str, str]:
    out, err = proc.communicate(timeout=60)
    return proc.returncode, out.decode(), (seen + err).decode(errors="replace")


def test_sigint_to_a_dry_run_commands_retract_spindle_ramp_down_and_zero_force_and_writes_the_report(tmp_path):
    proc = _start(tmp_path)
    seen = _wait_for_run_phase(proc)
    time.sleep(1.5)  # the spindle is up to speed
    proc.send_signal(signal.SIGINT)
    rc, out, err = _finish(proc, seen)
    assert rc == 130, (out, err)
    assert "Traceback" not in err and "Traceback" not in out
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["status"] == "interrupted"
    assert report["safe_stop"]["trigger"]["kind"] == "interrupted" and report["safe_stop"]["done_t_s"] is not None
    assert "interrupted: the safe stop ran; kept the log" in out
    assert f"report: {tmp_path / 'report.json'}" in out and f"log: {tmp_path / 'dry_run.h5'}" in out
    log = read_log(tmp_path / "dry_run.h5")
    stopping = log["cycles"]["phase"] == PHASES["safe_stop"]
    assert stopping.sum() > 10 and stopping[-1]
    sent = dict(zip(log["command_names"], log["sent"][stopping].T))
    state = dict(zip(log["state_names"], log["state"][stopping].T))
    assert np.all(sent["actuator/force"] == 0.0) and np.all(sent["actuator/enable"] == 0.0)  # zero force
    assert np.all(sent["spindle/speed"] == 0.0) and sent["spindle/enable"][0] == 1.0  # ramp-down, drive enabled
    assert state["spindle/speed"][0] > 100.0 and state["spindle/speed"][-1] < 5.0  # and it did ramp down
    q = np.column_stack([sent[f"arm/joint_{k}/position"] for k in range(1, 7)])
    assert np.abs(q[-1] - q[0]).max() > 1e-3  # the retract moved the arm


def test_sigstop_of_the_loop_longer_than_the_stall_limit_starts_the_safe_stop_as_a_host_stall(tmp_path):
    proc = _start(tmp_path)
    seen = _wait_for_run_phase(proc)
    time.sleep(0.5)
    t_stop = time.monotonic()
    os.kill(proc.pid, signal.SIGSTOP)  # the emulators run on: only the loop stalls
    time.sleep(0.4)
    os.kill(proc.pid, signal.SIGCONT)
    t_cont = time.monotonic()
    rc, out, err = _finish(proc, seen)
    report = json.loads((tmp_path / "report.json").read_text())
    assert rc == 3 and report["status"] == "safe_stop", (out, err)
    trip = report["safe_stop"]["trigger"]
    assert (trip["kind"], trip["cause"]) == ("stall", "host"), trip
    assert t_stop < trip["t_s"] < t_cont + 0.1 and trip["age_s"] > 0.3
    assert report["stalls"]["host_stalls"] >= 1
    assert "(host stall)" in out
