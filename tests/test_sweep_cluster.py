"""Sweeps on a real two-node Ray cluster on 127.0.0.1: a killed node's job is retried, a stopped sweep resumes.

The cluster (``ray start --head`` and ``ray start --address``, one CPU each) is started and
stopped by the module's fixture; each sweep's driver is a separate process
(``tests/sweep_support.py``), as a user's ``grindcell ... --address`` would be.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from signal_support import as_foreground
from sweep_support import ROOT, Cluster

from policy.sweep import attempts
from policy.sweep.ray_backend import ray_available

pytestmark = pytest.mark.skipif(not ray_available(), reason="needs the [cluster] extra (ray)")
JOBS, SECONDS = 6, 4.0


@pytest.fixture(scope="module")
def cluster():
    c = Cluster()
    try:
        c.start_head()
        c.wait_nodes(1)  # the head is up before a node joins it
        c.start_node("n2")
        c.wait_nodes(2)
        yield c
    finally:
        c.stop()


def _driver(root: Path, cluster: Cluster) -> subprocess.Popen:
    script = str(ROOT / "tests" / "sweep_support.py")
    cmd = [sys.executable, script, str(root), cluster.address, str(JOBS), str(SECONDS)]
    return subprocess.Popen(
        cmd,
        env=cluster.env("driver"),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        preexec_fn=as_foreground,
    )


def _result(proc: subprocess.Popen, timeout_s: float = 240.0) -> dict:
    out, _ = proc.communicate(timeout=timeout_s)
    lines = [line for line in out.splitlines() if line.startswith("RESULT ")]
    assert proc.returncode == 0 and lines, out[-3000:]
    return json.loads(lines[-1].removeprefix("RESULT "))


def _finished(root: Path) -> set[str]:
    return {p.parent.name for p in root.glob("*/result.json")}


def _wait_for(predicate, proc: subprocess.Popen, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert proc.poll() is None, proc.communicate()[0][-3000:]
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.1)


def test_a_sweep_stopped_and_restarted_does_not_redo_finished_jobs(cluster, tmp_path):
    proc = _driver(tmp_path, cluster)
    _wait_for(lambda: len(_finished(tmp_path)) >= 2, proc)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode != 0 and "test sweep stopped by" in out and "the same command resumes" in out, out[-3000:]
    before = _finished(tmp_path)
    assert 2 <= len(before) < JOBS
    again = _result(_driver(tmp_path, cluster))
    assert set(again["reused"]) == before and not set(again["ran"]) & before
    assert sorted(again["ran"]) == sorted(set(again["ran"])) and len(again["records"]) == JOBS
    for key in before:  # a finished job was never started again
        assert len(attempts(tmp_path / key)) == 1
    assert {k: r["metrics"]["square"] for k, r in again["records"].items()} == {f"s{i}": i * i for i in range(JOBS)}


def test_a_sweep_whose_worker_node_is_killed_finishes_every_job_exactly_once(cluster, tmp_path):
    proc = _driver(tmp_path, cluster)

    def running_on_n2() -> list[str]:
        return [p.parent.name for p in tmp_path.glob("*/started-n2") if not (p.parent / "result.json").exists()]

    _wait_for(lambda: bool(running_on_n2()), proc)
    victims = running_on_n2()
    cluster.kill("n2")
    result = _result(proc)
    records = result["records"]
    assert len(records) == JOBS and sorted(result["ran"]) == sorted(set(result["ran"]))
    assert {k: r["metrics"]["square"] for k, r in records.items()} == {f"s{i}": i * i for i in range(JOBS)}
    assert sorted(p.parent.name for p in tmp_path.glob("*/result.json")) == sorted(records)
    for key in victims:  # the job on the killed node ran again, on the head, and counts once
        assert records[key]["attempt"] == 2 and records[key]["metrics"]["node_label"] == "head"
        assert len(attempts(tmp_path / key)) == 2
    assert all(os.path.getsize(tmp_path / k / "result.json") > 0 for k in records)
