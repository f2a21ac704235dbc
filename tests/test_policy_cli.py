"""``grindcell train ALGO`` and ``grindcell evaluate`` at tiny budgets: files written, no NaN."""

import argparse
import csv
import json
import math

import pytest

from policy.cli import field_docs, register
from policy.env import BatchedZoneEnv
from policy.maml_ppo_be import MAMLPPOBEConfig


def run_cli(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="grindcell")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


def test_every_config_field_has_a_docstring():
    docs = field_docs(MAMLPPOBEConfig)
    import dataclasses

    missing = [f.name for f in dataclasses.fields(MAMLPPOBEConfig) if not docs.get(f.name)]
    assert missing == []
    assert docs["beta"].startswith("Optimization factor beta of Eq. 5")


@pytest.mark.parametrize("algo", ["ppo", "maml-ppo-be"])
def test_train_subcommand_writes_checkpoint_and_curves(algo, tmp_path, capsys):
    small = ["--total-steps", "200", "--n-envs", "4", "--n-steps", "25", "--batch-size", "50", "--n-epochs", "1"]
    if algo == "maml-ppo-be":
        small += ["--meta-batch-tasks", "2", "--test-samples", "50", "--meta-epochs", "1"]
    export = tmp_path / "policy.pt"
    argv = ["train", algo, "--out", str(tmp_path), "--no-progress", "--tasks", "test", "--export", str(export)]
    rc = run_cli([*argv, *small])
    assert rc == 0
    out = capsys.readouterr().out
    assert f"checkpoint: {tmp_path / 'checkpoint.pt'}" in out
    assert f"exported policy: {export}" in out and export.stat().st_size < (tmp_path / "checkpoint.pt").stat().st_size
    with open(tmp_path / "losses.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert rows and all(math.isfinite(float(v)) for r in rows for v in r.values() if v)


def test_evaluate_subcommand_prints_and_writes_metrics(tmp_path, capsys):
    rc = run_cli(["evaluate", "model-based", "--zones", "5", "--out", str(tmp_path)])
    assert rc == 0
    assert "in band" in capsys.readouterr().out
    data = json.loads((tmp_path / "metrics.json").read_text())
    assert len(data["tasks"]) == 5
    assert 0.0 <= data["summary"]["points_in_band"] <= 1.0
    assert (tmp_path / "metrics.csv").is_file()


def test_evaluate_under_the_cells_guard_of_the_stop_rule(tmp_path, monkeypatch):
    seen = []
    real = BatchedZoneEnv.__init__

    def spy(self, tasks=None, num_envs=1, config=None, seed=0, catalogue=None):
        seen.append(config.stop_guard_mm)
        real(self, tasks, num_envs, config, seed, catalogue)

    monkeypatch.setattr(BatchedZoneEnv, "__init__", spy)
    assert run_cli(["evaluate", "model-based", "--zones", "5", "--stop-guard-mm", "0.01", "--out", str(tmp_path)]) == 0
    assert seen and set(seen) == {0.01}  # every adaptation and evaluation env judges zones by the cell's guard
    assert json.loads((tmp_path / "metrics.json").read_text())["info"]["stop_guard_mm"] == 0.01
    seen.clear()
    assert run_cli(["evaluate", "model-based", "--zones", "5", "--out", str(tmp_path)]) == 0
    assert set(seen) == {0.0}  # by default the MDP's own
