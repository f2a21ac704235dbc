"""``grindcell episode --seeds A-B``: one folder per seed, a table over the seeds (mean and 95 % interval), resumable.

The sweep machinery is tested with ``sweep_support.stub_episode``, a test double that writes
a made-up summary.json in place of an episode; the real episode's run is tested where the
episode writes summary.json (``test_a_real_episode_sweep_...``).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from sweep_support import stub_episode

from cell import episode_sweep
from cell.cli import main
from cell.seeds_summary import FIGURES, read_seed_summary
from models.errors import ConfigError
from policy.stats import bootstrap_ci
from policy.sweep import attempts

SMALL = """
[episode]
seed = 0
cabin_vertices = 5000
max_passes = 4

[[region]]
name = "A"
coating = "TR-52"
target_mm = 1.2
grit = 320
thickness_mm = [1.30, 1.45]
axial_mm = [-130.0, -100.0]
arc_mm = [-110.0, -80.0]
patches = 1
"""


@pytest.fixture
def small(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    return path


def test_seeds_write_one_folder_each_and_a_table_of_means_and_intervals(small, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(episode_sweep, "episode_job", stub_episode)
    out = tmp_path / "out"
    assert main(["episode", str(small), "--seeds", "0-3", "--out", str(out), "--workers", "1", "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert f"seeds table: {out / 'seeds_summary.md'}, {out / 'seeds_summary.json'}" in printed
    assert sorted(p.name for p in out.glob("seed*") if p.is_dir()) == ["seed0", "seed1", "seed2", "seed3"]
    data = json.loads((out / "seeds_summary.json").read_text())
    assert data["seeds"] == [0, 1, 2, 3] and list(data["figures"]) == [k for k, *_ in FIGURES]
    made = [json.loads((out / f"seed{s}" / "summary.json").read_text()) for s in range(4)]
    for key, *_ in FIGURES:
        values = [m[key] for m in made if m[key] is not None]
        fig = data["figures"][key]
        assert fig["n"] == len(values) and fig["mean"] == pytest.approx(np.mean(values))
        ci = bootstrap_ci(values, seed=0)
        assert (fig["low"], fig["high"]) == pytest.approx((ci.low, ci.high))
    assert data["figures"]["wall_time_s"]["n"] == 3  # seed 2's episode left its wall time empty
    text = (out / "seeds_summary.md").read_text()
    assert "| area in band [%] | 91.5 | [90.5, 92.5] | 4 |" in text
    assert "| 2 | 92.0 | 0.0 | 7.0 | 0.0 | 93.8 | 0 | 2 | 12 | n/a |" in text
    assert "| wall time [s] | 61 |" in text and text in printed


def test_a_stopped_episode_sweep_goes_on_from_its_finished_seeds(small, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(episode_sweep, "episode_job", stub_episode)
    out = tmp_path / "out"
    argv = ["episode", str(small), "--seeds", "3-5", "--out", str(out), "--workers", "1", "--quiet"]
    assert main([*argv, "--max-jobs", "2"]) == 0
    assert "seeds are left; the same command runs them" in capsys.readouterr().out
    assert not (out / "seeds_summary.md").exists()
    assert main(argv) == 0
    assert "3 jobs, 2 finished earlier, 1 to run in process" in capsys.readouterr().out
    assert [len(attempts(out / f"seed{s}")) for s in (3, 4, 5)] == [1, 1, 1]
    small.write_text(SMALL.replace("max_passes = 4", "max_passes = 5"))  # an edited file: every seed again
    assert main(argv) == 0
    assert [len(attempts(out / f"seed{s}")) for s in (3, 4, 5)] == [2, 2, 2]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--view"], "--view shows one episode; it cannot be combined with --seeds"),
        (["--seed", "1"], "argument --seed: not allowed with argument --seeds"),
    ],
)
def test_seeds_with_a_single_episodes_option_is_refused(small, tmp_path, extra, message, capsys):
    assert main(["episode", str(small), "--seeds", "0-1", "--out", str(tmp_path), *extra]) == 2
    assert message in capsys.readouterr().err
    assert not list(tmp_path.glob("seed*/attempts.jsonl"))


def test_a_summary_without_a_figure_is_refused_naming_file_and_key(tmp_path):
    (tmp_path / "summary.json").write_text(json.dumps({"area_in_band": 1.0}))
    with pytest.raises(ConfigError, match=r"summary\.json' lacks area_below_target, area_above_band"):
        read_seed_summary(tmp_path)
    figures = {k: 1 for k, *_ in FIGURES} | {"zones": "two"}
    (tmp_path / "summary.json").write_text(json.dumps(figures))
    with pytest.raises(ConfigError, match=r"zones = 'two' is not a number"):
        read_seed_summary(tmp_path)


def _writes_summary_json() -> bool:
    from cell.episode import EpisodeResult

    return "summary_json" in {f.name for f in dataclasses.fields(EpisodeResult)}


@pytest.mark.skipif(not _writes_summary_json(), reason="this episode writes no summary.json yet")
def test_a_real_episode_sweep_over_two_seeds_writes_the_table(small, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["episode", str(small), "--seeds", "0-1", "--out", str(out), "--workers", "1", "--quiet"]) == 0
    data = json.loads((out / "seeds_summary.json").read_text())
    for s in (0, 1):
        own = json.loads((out / f"seed{s}" / "summary.json").read_text())
        assert data["per_seed"][str(s)]["area_in_band"] == own["area_in_band"]
        assert (out / f"seed{s}" / f"episode-seed{s}.h5").is_file()


def test_a_shipped_decision_maker_by_name_runs_as_its_checkpoint_file(small, tmp_path):
    """``--decision maml-ppo-be`` with ``--seeds``: the jobs get the shipped file, not a path named so."""
    from policy.decision import SHIPPED

    _, jobs = episode_sweep.episode_jobs(str(small), (0, 1), "maml-ppo-be", str(tmp_path / "out"))
    assert {job.kwargs["decision"] for job in jobs} == {str(SHIPPED["maml-ppo-be"])}
    assert all(job.kwargs["decision_sha256"] for job in jobs)
