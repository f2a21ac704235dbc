"""A run records its user catalogue by content; training, SB3 runs and the report refuse to go on with another."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re

import pytest
import torch

from cell.cli import main
from models.catalogue import load_catalogue
from models.errors import CheckpointError, ConfigError
from policy import report, report_jobs
from policy.checkpoint import load_checkpoint, save_checkpoint
from policy.ppo import PPOConfig
from policy.report import ReportConfig
from policy.report_jobs import RUNS_CATALOGUE_NAME, check_runs_catalogue, t7_job
from policy.run_catalogue import file_record
from policy.sb3_baselines import SACConfig, train_sb3
from policy.tasks import Task
from policy.train import train

USER = "[coating.TR-48]\npreston_k = 1.4e-4\n"
OTHER = "[coating.TR-48]\npreston_k = 0.9e-4\n"
SMALL = PPOConfig(total_steps=200, n_envs=4, n_steps=25, batch_size=50, n_epochs=1)
TASK = Task("t", "TR-48", 0.8, 240, 20.0, (1.2, 1.6))
SHIPPED = "none (the shipped catalogue alone)"
SHIPPED_WAY = "the shipped catalogue alone (no --catalogue and no `catalogue` in the task file)"


def sha(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def named(path, text: str) -> str:
    """How the messages name a catalogue file of this content."""
    return f"{str(path)!r} (sha256 {sha(text)[:16]})"


@pytest.fixture
def user(tmp_path):
    path = tmp_path / "user.toml"
    path.write_text(USER)
    return path


def run(folder, catalogue=None, **kw):
    return train("ppo", SMALL, folder, seed=0, tasks=[TASK], progress=False, catalogue=catalogue, **kw)


def test_a_checkpoint_records_the_catalogue_by_path_and_content(user, tmp_path):
    run(tmp_path / "r", load_catalogue(user), stop_after=1)
    saved = load_checkpoint(tmp_path / "r" / "checkpoint.pt")
    assert saved["catalogue"] == {"file": str(user), "sha256": sha(USER)}
    info = json.loads((tmp_path / "r" / "run.json").read_text())
    assert info["catalogue"] == str(user) and info["catalogue_sha256"] == sha(USER)
    run(tmp_path / "s", stop_after=1)
    assert load_checkpoint(tmp_path / "s" / "checkpoint.pt")["catalogue"] is None


def test_a_run_resumed_with_its_catalogue_edited_is_refused_naming_the_checkpoint_and_both_digests(user, tmp_path):
    run(tmp_path / "r", load_catalogue(user), stop_after=1)
    user.write_text(USER + "# edited\n")
    ckpt = str(tmp_path / "r" / "checkpoint.pt")
    with pytest.raises(CheckpointError) as info:
        run(tmp_path / "r", load_catalogue(user))
    assert str(info.value) == (
        f"checkpoint {ckpt!r}: catalogue = {named(user, USER)}, the one it was made with; requested "
        f"{named(user, USER + '# edited' + chr(10))}, the same file edited since; allowed: the catalogue it was "
        f"made with, {named(user, USER)}, or a new run folder (--out) for the new catalogue"
    )
    user.write_text(USER)  # the content it was made with: the run goes on to its end
    assert run(tmp_path / "r", load_catalogue(user)).finished
    copy = tmp_path / "copy.toml"  # the content counts, not the path
    copy.write_text(USER)
    assert run(tmp_path / "r", load_catalogue(copy)).iterations == 2


def test_a_catalogue_added_or_dropped_on_resume_is_refused(user, tmp_path):
    run(tmp_path / "plain", stop_after=1)
    plain = str(tmp_path / "plain" / "checkpoint.pt")
    with pytest.raises(CheckpointError) as info:
        run(tmp_path / "plain", load_catalogue(user))
    assert str(info.value) == (
        f"checkpoint {plain!r}: catalogue = {SHIPPED}, the one it was made with; requested {named(user, USER)}; "
        f"allowed: {SHIPPED_WAY}, or a new run folder (--out) for the new catalogue"
    )
    run(tmp_path / "own", load_catalogue(user), stop_after=1)
    with pytest.raises(CheckpointError, match=rf"requested {re.escape(SHIPPED)}; allowed: the catalogue it was made"):
        run(tmp_path / "own", None)


def test_a_checkpoint_from_before_the_records_resumes_only_without_a_user_catalogue(user, tmp_path):
    run(tmp_path / "r", stop_after=1)
    path = tmp_path / "r" / "checkpoint.pt"
    saved = load_checkpoint(path)
    del saved["catalogue"]
    save_checkpoint(path, saved)
    with pytest.raises(CheckpointError) as info:
        run(tmp_path / "r", load_catalogue(user))
    assert str(info.value) == (
        f"checkpoint {str(path)!r} records no catalogue (written by an older grindcell); requested catalogue "
        f"{named(user, USER)}; allowed: no user catalogue, or a new run folder (--out) for the new catalogue"
    )
    assert run(tmp_path / "r").finished


def test_train_resumed_with_another_catalogue_exits_2_naming_both(user, tmp_path, capsys):
    other = tmp_path / "other.toml"
    other.write_text(OTHER)
    small = ["--total-steps", "200", "--n-envs", "4", "--n-steps", "25", "--batch-size", "50", "--n-epochs", "1"]
    argv = ["train", "ppo", "--out", str(tmp_path / "t"), "--no-progress", *small]
    assert main([*argv, "--catalogue", str(user)]) == 0
    capsys.readouterr()
    assert main([*argv, "--catalogue", str(other)]) == 2
    err = capsys.readouterr().err
    ckpt = str(tmp_path / "t" / "checkpoint.pt")
    assert err.startswith(f"grindcell train: error: checkpoint {ckpt!r}: catalogue = {named(user, USER)}, the one ")
    assert f"requested {named(other, OTHER)}; allowed: the catalogue it was made with, {named(user, USER)}, " in err
    assert main(argv) == 2 and f"requested {SHIPPED}; " in capsys.readouterr().err
    assert main([*argv, "--catalogue", str(user)]) == 0  # the run's own catalogue: finished, nothing to do


def test_a_finished_sb3_run_made_with_another_catalogue_is_refused(user, tmp_path):
    cfg = SACConfig(total_steps=10)
    info = {"algo": "sac", "seed": 0, "config": dataclasses.asdict(cfg), "tasks": ["t"], "catalogue": None}
    (tmp_path / "model.zip").write_bytes(b"")  # never loaded: the run is refused first
    (tmp_path / "run.json").write_text(json.dumps(info))
    with pytest.raises(CheckpointError) as caught:
        train_sb3("sac", cfg, tmp_path, 0, [TASK], catalogue=load_catalogue(user))
    assert str(caught.value) == (
        f"finished run {str(tmp_path / 'run.json')!r}: catalogue = {SHIPPED}, the one it was made with; requested "
        f"{named(user, USER)}; allowed: {SHIPPED_WAY}, or a new run folder for the new catalogue"
    )


def test_report_jobs_carry_the_catalogue_and_the_specs_without_one_stay_as_they_were(user, tmp_path):
    cfg = ReportConfig(seeds=1)
    plain = report_jobs.report_jobs(cfg, tmp_path)
    assert {tuple(j.kwargs) for j in plain} == {
        ("settings", "algo", "seed", "runs"),
        ("settings", "algo", "target", "seed", "runs"),
    }
    record = file_record(user)
    assert record == {"file": str(user.resolve()), "sha256": sha(USER)}
    jobs = report_jobs.report_jobs(cfg, tmp_path, record)
    assert [j.key for j in jobs] == [j.key for j in plain]
    assert {(j.kwargs["catalogue"], j.kwargs["catalogue_sha256"]) for j in jobs} == {(str(user.resolve()), sha(USER))}


def test_a_report_job_trains_and_evaluates_with_its_catalogue(user, tmp_path, monkeypatch):
    seen = []
    evaluate = report.evaluate

    def spy(*args, **kwargs):
        seen.append(kwargs.get("catalogue", args[7] if len(args) > 7 else None))
        return evaluate(*args, **kwargs)

    monkeypatch.setattr(report, "evaluate", spy)
    record = file_record(user)
    settings = {k: getattr(report.quick_config(), k) for k in report_jobs.T7_SETTINGS}
    kwargs = {"settings": settings, "seed": 0, "runs": str(tmp_path), "catalogue": record["file"]}
    t7_job(tmp_path / "x", algo="ppo", catalogue_sha256=record["sha256"], **kwargs)
    assert seen and all(c is not None and c.user_sha256 == sha(USER) for c in seen)
    ckpt = tmp_path / "t7-320" / "ppo" / "seed0" / "checkpoint.pt"
    assert load_checkpoint(ckpt)["catalogue"] == record
    user.write_text(OTHER)
    with pytest.raises(ConfigError, match="changed while the sweep ran"):
        t7_job(tmp_path / "x", algo="ppo", catalogue_sha256=record["sha256"], **kwargs)
    with pytest.raises(CheckpointError, match=rf"^checkpoint {re.escape(repr(str(ckpt)))}: catalogue = "):
        t7_job(tmp_path / "x", algo="ppo", catalogue_sha256=sha(OTHER), **kwargs)  # the backstop of a job


def test_a_runs_folder_keeps_the_catalogue_it_was_made_with(user, tmp_path):
    runs = tmp_path / "runs"
    runs.mkdir()
    record = file_record(user)
    check_runs_catalogue(runs, record)
    assert json.loads((runs / RUNS_CATALOGUE_NAME).read_text()) == {"catalogue": record}
    check_runs_catalogue(runs, record)
    with pytest.raises(CheckpointError) as info:
        check_runs_catalogue(runs, None)
    where = f"runs folder record {str(runs / RUNS_CATALOGUE_NAME)!r}"
    assert str(info.value) == (
        f"{where}: catalogue = {named(user.resolve(), USER)}, the one it was made with; requested {SHIPPED}; "
        f"allowed: the catalogue it was made with, {named(user.resolve(), USER)}, or a new runs folder (--runs) "
        "for the new catalogue"
    )
    old = tmp_path / "old"  # the jobs of a report before --catalogue: the shipped catalogue
    (old / "t7-320").mkdir(parents=True)
    with pytest.raises(CheckpointError, match=r"^runs folder '.*old' \(no catalogue\.json: made before reports"):
        check_runs_catalogue(old, record)
    check_runs_catalogue(old, None)
    assert json.loads((old / RUNS_CATALOGUE_NAME).read_text()) == {"catalogue": None}
    (runs / RUNS_CATALOGUE_NAME).write_text("{")
    with pytest.raises(ConfigError, match=r"runs folder record '.*' is unreadable \(JSONDecodeError"):
        check_runs_catalogue(runs, record)


def test_the_report_runs_every_job_with_its_catalogue_records_it_and_refuses_another_on_resume(user, tmp_path, capsys):
    out, runs = tmp_path / "rep", tmp_path / "runs"
    argv = ["report", "--quick", "--out", str(out), "--runs", str(runs), "--no-progress", "--workers", "1"]
    assert main([*argv, "--catalogue", str(user)]) == 0
    record = file_record(user)
    results = list(runs.rglob("result.json"))
    assert len(results) == 16
    assert all(json.loads(p.read_text())["spec"]["kwargs"]["catalogue"] == record["file"] for p in results)
    assert all(torch.load(p, weights_only=False)["catalogue"] == record for p in runs.rglob("checkpoint.pt"))
    assert all(json.loads((p.parent / "run.json").read_text())["catalogue"] == record for p in runs.rglob("model.zip"))
    data = json.loads((out / "results.json").read_text())
    assert data["catalogue"] == record and f"--catalogue {user}" in data["command"]
    text = (out / "report.md").read_text()
    assert f"Catalogue: the user catalogue {named(user.resolve(), USER)} over the shipped one;" in text
    capsys.readouterr()
    other = tmp_path / "other.toml"
    other.write_text(OTHER)
    assert main([*argv, "--catalogue", str(other)]) == 2
    err = capsys.readouterr().err
    assert f"runs folder record {str(runs / RUNS_CATALOGUE_NAME)!r}: catalogue = {named(user.resolve(), USER)}" in err
    assert f"requested {named(other.resolve(), OTHER)}; allowed: " in err and "a new runs folder (--runs)" in err
    assert main(argv) == 2 and f"requested {SHIPPED}" in capsys.readouterr().err
    assert main(["report", "--render-only", "--out", str(out)]) == 0
    assert (out / "report.md").read_text() == text
    assert main(["report", "--render-only", "--out", str(out), "--catalogue", str(user)]) == 2
    assert "cannot be combined with --render-only" in capsys.readouterr().err
