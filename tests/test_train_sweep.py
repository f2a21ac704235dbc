"""``grindcell train ALGO --seeds A-B``: one run per seed, the same run as ``--seed N`` alone, never trained twice."""

from __future__ import annotations

import json

import pytest

from cell.cli import main
from policy.sweep import attempts
from policy.sweep.ray_backend import ray_available

SMALL = ["--tasks", "test", "--total-steps", "200", "--n-envs", "4", "--n-steps", "25", "--batch-size", "50"]
SMALL += ["--n-epochs", "1", "--no-progress"]


def test_seeds_train_one_run_each_and_a_second_call_trains_nothing(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["train", "ppo", "--seeds", "0-1", "--out", str(out), "--workers", "1", *SMALL]) == 0
    printed = capsys.readouterr().out
    for s in (0, 1):
        assert f"checkpoint: {out / f'seed{s}' / 'checkpoint.pt'}" in printed
        record = json.loads((out / f"seed{s}" / "result.json").read_text())
        assert record["metrics"]["transitions"] == 200 and record["metrics"]["iterations"] == 2
    assert main(["train", "ppo", "--seeds", "0-1", "--out", str(out), "--workers", "1", *SMALL]) == 0
    assert "2 jobs, 2 finished earlier, 0 to run" in capsys.readouterr().out
    assert [len(attempts(out / f"seed{s}")) for s in (0, 1)] == [1, 1]


@pytest.mark.skipif(not ray_available(), reason="needs the [cluster] extra (ray)")
def test_a_seed_trained_on_ray_is_the_run_its_seed_trains_alone(tmp_path):
    alone, swept = tmp_path / "alone", tmp_path / "swept"
    assert main(["train", "ppo", "--seed", "1", "--out", str(alone), *SMALL]) == 0
    assert main(["train", "ppo", "--seeds", "0-1", "--out", str(swept), "--workers", "2", *SMALL]) == 0
    for name in ("charts.csv", "losses.csv", "process.csv"):
        assert (swept / "seed1" / name).read_text() == (alone / name).read_text()
    assert {a["node"] is not None for s in (0, 1) for a in attempts(swept / f"seed{s}")} == {True}  # ran on Ray


def test_seeds_with_no_resume_is_refused_before_training(tmp_path, capsys):
    argv = ["train", "ppo", "--seeds", "0-1", "--out", str(tmp_path), "--no-resume", *SMALL]
    assert main(argv) == 2
    assert "--no-resume cannot be combined with --seeds" in capsys.readouterr().err
    assert not list(tmp_path.rglob("checkpoint.pt"))
