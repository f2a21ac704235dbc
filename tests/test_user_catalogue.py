"""User catalogues: a file of coatings and grits that adds to the shipped ones or overrides them,
read by the episode, the zone MDP, evaluate, train and calibrate, with the shipped checks."""

from __future__ import annotations

import dataclasses
import json
import types

import numpy as np
import pytest
from sweep_support import stub_episode

from cell import episode_sweep
from cell.cli import main
from cell.decision_bridge import DecisionBridge
from cell.episode_config import EpisodeConfig, RegionSpec, load_episode_config
from cell.recording import load_recording
from models.catalogue import CATALOGUE_DIR, default_catalogue, load_catalogue
from models.errors import CatalogueError, ConfigError
from models.sandpaper import SandpaperState
from models.zone_pass import ZonePassModel
from policy.env import BatchedZoneEnv, rate_normaliser
from policy.tasks import Task, load_task_set, resolve_task_set

USER = """
# a shipped coating changed in one key, a new coating and a shipped grit changed
[coating.TR-48]
preston_k = 1.4e-4

[coating.MY-7]
preston_k = 2.2e-4
exponent_shift = 0.02
loading_max = 0.3
loading_volume_mm3 = 3000.0
abrasiveness = 1.1
density_g_cm3 = 1.25

[sandpaper.240]
grit_factor = 1.2
"""
EPISODE = """
[episode]
catalogue = "materials/user.toml"
seed = 3
max_passes = 1
cabin_vertices = 5000
raster_phases = 1

[[region]]
name = "N"
coating = "MY-7"
target_mm = 0.8
grit = 240
thickness_mm = [0.95, 1.05]
axial_mm = [-130.0, -100.0]
arc_mm = [-110.0, -80.0]
patches = 1
"""
TASKS = """
catalogue = "materials/user.toml"

[[task]]
name = "new-coat"
coating = "MY-7"
target_mm = 0.8
grit = 240
usage_s = 20.0
thickness_mm = [1.2, 1.6]
k_factor = 1.05
"""
SHIPPED_COATINGS = str(CATALOGUE_DIR / "coatings.toml")
REGION = RegionSpec("S", "TR-48", 0.8, 240, (1.05, 1.15), axial_mm=(-40.0, 0.0), arc_mm=(-60.0, -20.0))


@pytest.fixture
def files(tmp_path):
    """The user catalogue in ``materials/`` and an episode and a task file that name it relatively."""
    (tmp_path / "materials").mkdir()
    user = tmp_path / "materials" / "user.toml"
    user.write_text(USER)
    (tmp_path / "episode.toml").write_text(EPISODE)
    (tmp_path / "tasks.toml").write_text(TASKS)
    return tmp_path, user


def test_a_user_file_overrides_a_shipped_coating_key_by_key_and_adds_a_new_one(files):
    _, user = files
    shipped, cat = default_catalogue(), load_catalogue(user)
    tr48, mine = cat.coating("TR-48"), cat.coating("MY-7")
    assert tr48.preston_k == 1.4e-4 and shipped.coating("TR-48").preston_k == 1.15e-4
    assert dataclasses.replace(tr48, preston_k=1.15e-4) == shipped.coating("TR-48")  # the other keys kept
    assert mine.preston_k == 2.2e-4 and mine.loading_volume_mm3 == 3000.0
    assert cat.sandpaper(240).grit_factor == 1.2 and cat.sandpaper(240).wear_work_kj == 290.0
    assert cat.preston_k("TR-48", 240) == pytest.approx(1.4e-4 * 1.2)
    assert sorted(cat.coatings) == ["MY-7", "TR-42A", "TR-42D", "TR-48", "TR-52"] and len(shipped.coatings) == 4
    assert cat.user_file == str(user) and shipped.user_file == ""


def test_the_episode_reads_its_catalogue_relative_to_its_file(files):
    root, user = files
    cfg = load_episode_config(root / "episode.toml")
    assert cfg.catalogue == str(root / "materials" / "user.toml")
    assert cfg.loaded_catalogue().coating("MY-7").preston_k == 2.2e-4
    override = load_episode_config(root / "episode.toml", catalogue=str(user))  # --catalogue FILE
    assert override.loaded_catalogue().user_file == str(user)


def test_the_overridden_preston_k_is_what_the_cell_and_the_mdp_read(files):
    _, user = files
    cat = load_catalogue(user)
    cfg = EpisodeConfig(regions=(REGION,), catalogue=str(user))
    model = ZonePassModel(12.0)
    paper = SandpaperState(240, 60.0, 3.0)
    shipped_rate = DecisionBridge("model-based", model, 0.005).nominal_rate(REGION, paper)
    user_rate = DecisionBridge("model-based", model, 0.005, catalogue=cfg.loaded_catalogue()).nominal_rate(
        REGION, paper
    )
    assert user_rate / shipped_rate == pytest.approx((1.4e-4 * 1.2) / (1.15e-4 * 1.3), rel=1e-9)
    task = Task("t", "TR-48", 0.8, 240, 20.0, (1.2, 1.6))
    env, base = BatchedZoneEnv([task], 2, catalogue=cat), BatchedZoneEnv([task], 2)
    assert env.dyn.arr.k_nom[0] == pytest.approx(1.4e-4 * 1.2) and base.dyn.arr.k_nom[0] == pytest.approx(1.15e-4 * 1.3)
    assert env.catalogue is cat and base.catalogue is default_catalogue()
    # Ma's normaliser stays on the shipped reference (TR-48 on P320), so checkpoints stay valid
    assert env.m0 == base.m0 == rate_normaliser(env.dyn.model)


def test_a_catalogue_that_only_adds_leaves_the_shipped_tasks_exactly_as_they_were(files, tmp_path):
    only_new = tmp_path / "new.toml"
    only_new.write_text(USER[USER.index("[coating.MY-7]") : USER.index("[sandpaper.240]")])
    tasks = resolve_task_set("test", 0).tasks
    runs = []
    for cat in (None, load_catalogue(only_new)):
        env = BatchedZoneEnv(tasks, 10, seed=4, catalogue=cat)
        obs, rng = [env.reset()], np.random.default_rng(1)
        for _ in range(5):
            obs.append(env.step(rng.uniform(-1, 1, (10, 3)))[0])
        runs.append(np.stack(obs))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_a_task_file_names_its_catalogue_and_the_command_line_replaces_it(files, tmp_path):
    root, user = files
    task_set = load_task_set(root / "tasks.toml")
    assert [t.coating for t in task_set.tasks] == ["MY-7"] and task_set.catalogue.user_file == str(user)
    other = tmp_path / "other.toml"
    other.write_text(USER.replace("[coating.MY-7]", "[coating.MY-9]"))
    with pytest.raises(CatalogueError) as info:
        resolve_task_set(str(root / "tasks.toml"), 0, load_catalogue(other))
    assert str(info.value) == (
        f"task file {str(root / 'tasks.toml')!r}: task[0] (new-coat).coating = 'MY-7': unknown coating 'MY-7'; "
        f"known: MY-9, TR-42A, TR-42D, TR-48, TR-52; neither {SHIPPED_COATINGS!r} nor {str(other)!r} defines it"
    )


def test_a_bad_value_in_a_user_file_names_the_file_table_key_value_and_what_is_allowed(files):
    root, user = files
    user.write_text(USER.replace("preston_k = 2.2e-4", "preston_k = 0.5"))
    with pytest.raises(CatalogueError) as info:
        load_catalogue(user)
    field = "coating.MY-7.preston_k = 0.5 is out of range; allowed: a finite number in [1e-06, 0.01]"
    assert str(info.value) == f"catalogue file {str(user)!r}: {field}"
    with pytest.raises(ConfigError) as info:  # through the episode file, before any work
        load_episode_config(root / "episode.toml")
    path = str(root / "materials" / "user.toml")
    head = f"episode file {str(root / 'episode.toml')!r}: episode.catalogue: catalogue file {path!r}"
    assert str(info.value) == f"{head}: {field}"
    user.write_text(USER.replace("grit_factor = 1.2", "grit_factr = 1.2"))
    with pytest.raises(CatalogueError, match=r"sandpaper\.240\.grit_factr: unknown key; did you mean 'grit_factor'"):
        load_catalogue(user)
    user.write_text("[coatings.MY-7]\npreston_k = 1e-4\n")
    with pytest.raises(CatalogueError, match=r"\[coatings\]: unknown top-level table; did you mean \[coating.NAME\]"):
        load_catalogue(user)


def test_a_coating_neither_catalogue_defines_names_both_files(files):
    root, _ = files
    (root / "episode.toml").write_text(EPISODE.replace('coating = "MY-7"', 'coating = "MY-8"'))
    with pytest.raises(ConfigError) as info:
        load_episode_config(root / "episode.toml")
    user = str(root / "materials" / "user.toml")
    assert str(info.value) == (
        f"episode file {str(root / 'episode.toml')!r}: region[0] (N).coating = 'MY-8': unknown coating 'MY-8'; "
        f"known: MY-7, TR-42A, TR-42D, TR-48, TR-52; neither {SHIPPED_COATINGS!r} nor {user!r} defines it"
    )
    (root / "episode.toml").write_text(EPISODE.replace("grit = 240", "grit = 500"))
    sandpapers = str(CATALOGUE_DIR / "sandpapers.toml")
    with pytest.raises(ConfigError, match=f"grit = 500: unknown sandpaper grit 500; .*{sandpapers}' nor '{user}'"):
        load_episode_config(root / "episode.toml")


def test_calibrate_with_a_catalogue_lists_the_new_coating_and_a_bad_file_exits_2(files, capsys):
    _, user = files
    assert main(["calibrate", "--catalogue", str(user)]) == 0
    out = capsys.readouterr().out
    assert "| MY-7 | P240 |" in out and "| TR-48 | P800 |" in out
    assert main(["calibrate"]) == 0
    assert "MY-7" not in capsys.readouterr().out
    user.write_text(USER.replace("loading_max = 0.3", "loading_max = 0.9"))
    assert main(["calibrate", "--catalogue", str(user)]) == 2
    assert "coating.MY-7.loading_max = 0.9 is out of range; allowed: a finite number in [0, 0.7]" in (
        capsys.readouterr().err
    )


def test_a_new_coating_is_ground_in_an_episode_and_evaluated_in_the_zone_mdp(files, capsys):
    root, _ = files
    out = root / "runs"
    assert main(["episode", str(root / "episode.toml"), "--out", str(out), "--quiet"]) == 0
    rec = load_recording(out / "seed3" / "episode-seed3.h5")
    used = json.loads(rec.attrs["catalogue"])
    assert used["coatings"]["MY-7"]["preston_k"] == 2.2e-4 and used["sandpapers"]["240"]["grit_factor"] == 1.2
    assert len(rec.passes["zone"]) >= 1 and (rec.initial_mm - rec.after_pass_mm[-1]).max() > 0.005
    capsys.readouterr()
    argv = ["evaluate", "model-based", "--tasks", str(root / "tasks.toml"), "--zones", "4", "--adapt-samples", "0"]
    assert main([*argv, "--out", str(root / "eval")]) == 0
    data = json.loads((root / "eval" / "metrics.json").read_text())
    assert [t["task"] for t in data["tasks"]] == ["new-coat"] and data["tasks"][0]["zones"] == 4
    assert data["info"]["catalogue"] == str(root / "materials" / "user.toml")
    assert 0.0 <= data["summary"]["points_in_band"] <= 1.0 and data["summary"]["passes"] >= 1.0
    other = root / "other.toml"
    other.write_text(USER.replace("[coating.MY-7]", "[coating.MY-9]"))
    assert main([*argv, "--catalogue", str(other), "--out", str(root / "eval2")]) == 2  # it replaces the file's
    assert "unknown coating 'MY-7'; known: MY-9, " in capsys.readouterr().err


def test_episode_catalogue_option_reaches_the_config_and_the_sweep_jobs(files, monkeypatch, capsys):
    root, user = files
    bare = root / "bare.toml"
    bare.write_text(EPISODE.replace('catalogue = "materials/user.toml"', ""))
    taken = root / "taken"
    taken.write_text("a file, not a folder")
    argv = ["episode", str(bare), "--quiet", "--out", str(taken)]
    assert main(argv) == 2
    assert "unknown coating 'MY-7'" in capsys.readouterr().err
    assert main([*argv, "--catalogue", str(user)]) == 2  # the config loads; the output folder is refused
    assert "unknown coating" not in (err := capsys.readouterr().err) and "output folder" in err
    seen = []

    def stub(folder, catalogue=None, catalogue_sha256="", **kwargs):
        seen.append(catalogue)
        return stub_episode(folder, **kwargs)

    monkeypatch.setattr(episode_sweep, "episode_job", stub)
    sweep = ["episode", str(bare), "--seeds", "0-1", "--out", str(root / "s"), "--workers", "1", "--quiet"]
    assert main([*sweep, "--catalogue", str(user)]) == 0
    assert seen == [str(user.resolve())] * 2


def test_train_takes_a_catalogue_for_a_task_file_without_one(files, tmp_path, capsys):
    root, user = files
    (root / "bare.toml").write_text(TASKS.replace('catalogue = "materials/user.toml"', ""))
    small = ["--total-steps", "100", "--n-envs", "4", "--n-steps", "25", "--batch-size", "50", "--n-epochs", "1"]
    argv = ["train", "ppo", "--tasks", str(root / "bare.toml"), "--out", str(tmp_path / "t"), "--no-progress"]
    assert main([*argv, *small]) == 2  # MY-7 is in no catalogue the command knows
    assert "unknown coating 'MY-7'" in capsys.readouterr().err
    assert main([*argv, *small, "--catalogue", str(user)]) == 0
    run = json.loads((tmp_path / "t" / "run.json").read_text())
    assert run["tasks"] == ["new-coat"] and run["catalogue"] == str(user)


def test_an_episode_sweep_hands_its_catalogue_to_every_job(files):
    root, user = files
    _, jobs = episode_sweep.episode_jobs(str(root / "episode.toml"), (0, 1), None, str(root / "out"))
    assert [j.kwargs["catalogue"] for j in jobs] == [str(user.resolve())] * 2
    assert len({j.kwargs["catalogue_sha256"] for j in jobs}) == 1
    plain = root / "plain.toml"
    plain.write_text(EPISODE.replace('catalogue = "materials/user.toml"', "").replace("MY-7", "TR-48"))
    _, jobs = episode_sweep.episode_jobs(str(plain), (0,), None, str(root / "out2"))
    assert "catalogue" not in jobs[0].kwargs  # the specs of sweeps without one stay as they were
    _, jobs = episode_sweep.episode_jobs(str(plain), (0,), None, str(root / "out3"), catalogue=str(user))
    assert jobs[0].kwargs["catalogue"] == str(user.resolve())


def test_a_training_sweep_hands_its_catalogue_to_every_job_and_a_job_trains_with_it(files, tmp_path, monkeypatch):
    from policy import train_sweep

    root, user = files
    (root / "bare.toml").write_text(TASKS.replace('catalogue = "materials/user.toml"', ""))
    jobs = []

    def capture(given, *args, **kwargs):
        jobs.extend(given)
        return types.SimpleNamespace(records={})

    monkeypatch.setattr(train_sweep, "run_sweep", capture)
    small = ["--total-steps", "100", "--n-envs", "4", "--n-steps", "25", "--batch-size", "50", "--n-epochs", "1"]
    argv = ["train", "ppo", "--seeds", "0-1", "--tasks", str(root / "bare.toml"), "--out", str(tmp_path / "s")]
    assert main([*argv, "--catalogue", str(user), "--workers", "1", "--no-progress", *small]) == 0
    assert [j.kwargs["catalogue"] for j in jobs] == [str(user.resolve())] * 2 and jobs[0].kwargs["catalogue_sha256"]
    folder = tmp_path / "s" / "seed0"
    done = train_sweep.train_job(folder, **jobs[0].kwargs)
    assert done["iterations"] == 1 and json.loads((folder / "run.json").read_text())["catalogue"] == str(user.resolve())
    user.write_text(USER + "\n# edited\n")
    with pytest.raises(ConfigError, match="changed while the sweep ran"):
        train_sweep.train_job(folder, **jobs[1].kwargs)
