"""Ctrl-C and SIGTERM: runs stop at a clean point, keep complete files, exit 130, print no traceback."""

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import torch
from signal_support import as_foreground

from cell.recording import load_recording
from policy.checkpoint import load_checkpoint

ROOT = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1"}
SMALL_TOML = """
[episode]
max_passes = 2
cabin_vertices = 12000
raster_phases = 1

[[region]]
name = "S"
coating = "TR-48"
target_mm = 0.8
grit = 240
thickness_mm = [1.05, 1.15]
axial_mm = [-40.0, 0.0]
arc_mm = [-60.0, -20.0]
patches = 1
"""


def _grindcell(*argv: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "cell.cli", *argv]
    return subprocess.Popen(
        cmd, cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=as_foreground
    )


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_sigint_during_an_episode_leaves_a_complete_readable_partial_recording_and_exits_130(tmp_path):
    config = tmp_path / "small.toml"
    config.write_text(SMALL_TOML)
    config.write_text(SMALL_TOML.replace("max_passes = 2", "max_passes = 6").replace("[1.05, 1.15]", "[2.5, 2.6]"))
    child = _grindcell("episode", str(config), "--out", str(tmp_path / "out"))
    try:
        seen = ""
        while "| 1/6 " not in seen and child.poll() is None:  # the progress bar: the first pass is done
            seen += child.stderr.read(1)
        child.send_signal(signal.SIGINT)  # during the second pass
        _, err = child.communicate(timeout=120)
    finally:
        child.kill()
    assert child.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert "grindcell episode: interrupted: episode stopped by" in err
    recording = tmp_path / "out" / "seed0" / "episode-seed0.h5"
    assert f"kept: {recording}" in err
    rec = load_recording(recording)
    assert rec.attrs["complete"] is False and "SIGINT" in rec.attrs["stopped"]
    assert len(rec.after_pass_mm) == len(rec.passes["zone"]) >= 1  # whole passes only
    assert len(rec.passes["zone"]) < 6
    assert (tmp_path / "out" / "seed0" / "summary.md").read_text().startswith("**Incomplete**: stopped by")
    assert not [p for p in (tmp_path / "out" / "seed0").iterdir() if p.name.startswith(".")]  # no temporaries

    from cell.viewer.replay import ReplayViewer

    viewer = ReplayViewer(rec, port=_free_port())
    try:
        viewer.seek(viewer.timeline.end_s)
    finally:
        viewer.close()


TRAIN = ["train", "ppo", "--tasks", "test", "--n-envs", "4", "--n-steps", "25", "--batch-size", "50"]
TRAIN += ["--n-epochs", "1", "--total-steps", "3000", "--checkpoint-every", "1000", "--no-progress", "--seed", "2"]


def test_sigterm_during_training_checkpoints_the_iteration_and_the_resume_equals_an_uninterrupted_run(tmp_path):
    from cell.cli import main

    part, full = tmp_path / "part", tmp_path / "full"
    child = _grindcell(*TRAIN, "--out", str(part))
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and child.poll() is None:
            charts = part / "charts.csv"
            if charts.exists() and len(charts.read_text().splitlines()) > 4:
                break
            time.sleep(0.05)
        child.send_signal(signal.SIGTERM)
        _, err = child.communicate(timeout=120)
    finally:
        child.kill()
    assert child.returncode == 130, err
    assert "Traceback" not in err and "training stopped by SIGTERM after iteration" in err
    stopped = load_checkpoint(part / "checkpoint.pt")["iteration"]
    assert 4 <= stopped < 30  # checkpointed where it stopped, not at --checkpoint-every 1000
    assert main([*TRAIN, "--out", str(part)]) == 0
    assert main([*TRAIN, "--out", str(full)]) == 0
    a, b = load_checkpoint(part / "checkpoint.pt"), load_checkpoint(full / "checkpoint.pt")
    assert a["iteration"] == b["iteration"] == 30
    sa, sb = a["learner"]["model"], b["learner"]["model"]
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert (part / "charts.csv").read_text() == (full / "charts.csv").read_text()


def test_view_on_an_impossible_port_or_a_foreign_host_says_why_and_exits_2():
    for argv, why in (
        (["view", "--port", "70000"], "argument --port: 70000 is out of range; allowed: a whole number in [1, 65535]"),
        (["view", "--host", "192.0.2.1"], "the viewer cannot listen on 192.0.2.1:8080: it is not an address of"),
        (["episode", "--view", "--port", "0"], "argument --port: 0 is out of range"),
    ):
        child = _grindcell(*argv)
        _, err = child.communicate(timeout=30)  # it must not hang
        assert child.returncode == 2 and why in err and "Traceback" not in err, err


def test_view_refusal_takes_under_a_second(capsys):
    from cell.cli import main

    for argv in (["view", "--port", "70000"], ["view", "--host", "192.0.2.1"]):
        t0 = time.perf_counter()
        assert main(argv) == 2
        assert time.perf_counter() - t0 < 1.0
    assert "Traceback" not in capsys.readouterr().err
