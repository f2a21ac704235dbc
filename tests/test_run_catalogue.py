"""A run records its user catalogue by content; a training run refuses to go on with another."""

from __future__ import annotations

import hashlib
import json
import re

import pytest

from cell.cli import main
from models.catalogue import load_catalogue
from models.errors import CheckpointError
from policy.checkpoint import load_checkpoint, save_checkpoint
from policy.ppo import PPOConfig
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
