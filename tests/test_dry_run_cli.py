"""``grindcell dry-run`` refuses bad arguments, files and output folders before any work, naming each."""

from __future__ import annotations

import os
import time

import pytest

from cell.cli import main as cli_main
from models.outputs import prepare_out_dir


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--rate-hz", "nan"], "--rate-hz: nan is not a finite number; allowed: a finite number in [1, 5000] Hz"),
        (["--rate-hz", "0"], "--rate-hz: 0 is out of range; allowed: a finite number in [1, 5000] Hz"),
        (["--duration-s", "-1"], "--duration-s: -1 is out of range; allowed: a finite number in [0.01, 86400] s"),
        (["--force-n", "100"], "--force-n: 100 is out of range; allowed: a finite number in [15, 65] N"),
        (["--spindle-rpm", "inf"], "--spindle-rpm: inf is not a finite number; allowed: a finite number in [100, 600]"),
        (["--rt-priority", "120"], "--rt-priority: 120 is out of range; allowed: a whole number in [0, 99]"),
        (["--episode", "--zones", "0"], "--zones: 0 is out of range; allowed: a whole number in [1, 10000]"),
        (["--feed-mm-s", "5"], "--feed-mm-s: applies with --episode only"),
        (
            ["--arm", "127.0.0.1:70000"],
            "--arm: 127.0.0.1:70000 has a bad port: 70000 is out of range; allowed: a whole",
        ),
        (["--arm", "127.0.0.1"], "--arm: '127.0.0.1' is not HOST:PORT"),
        (["--arm", "127.0.0.1:502"], "--arm, --spindle, --actuator: give all three, or none"),
        (["--trajectory", "missing.npz"], "--trajectory: 'missing.npz' does not exist; allowed: a trajectory .npz"),
        (["--episode", "missing.toml"], "--episode: 'missing.toml' does not exist; allowed: an episode TOML file"),
        (["--episode", "--trajectory", "tests"], "--trajectory: 'tests' is a folder"),
        (["--twin", ""], "--twin: '' is not a twin; allowed: 'first-order', 'mujoco' or 'package.module:factory'"),
        (["--twin", "plant"], "--twin: 'plant' is not a twin"),
    ],
)
def test_bad_arguments_fail_before_any_work_naming_the_argument(tmp_path, capsys, argv, message):
    t0 = time.monotonic()
    rc = cli_main(["dry-run", "--out", str(tmp_path / "out"), *argv])
    err = capsys.readouterr().err
    assert rc == 2 and time.monotonic() - t0 < 1.0
    assert "grindcell dry-run: error: argument" in err and message in err, err
    assert "Traceback" not in err and not (tmp_path / "out").exists()


def test_a_limits_file_with_a_misspelled_key_fails_naming_the_file_and_the_closest_key(tmp_path, capsys):
    limits = tmp_path / "limits.toml"
    limits.write_text("format_version = 1\n[watchdog]\nstall_limit_ms = { arm = 50.0, spindel = 50.0 }\n")
    rc = cli_main(["dry-run", "--limits", str(limits), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2
    assert f"limits file '{limits}': watchdog.stall_limit_ms.spindel: unknown key; did you mean 'spindle'?" in err


def test_a_stall_limit_not_below_a_drives_own_timeout_is_refused(tmp_path, capsys):
    limits = tmp_path / "limits.toml"
    limits.write_text("format_version = 1\n[watchdog]\nstall_limit_ms = { actuator = 250.0 }\n")
    rc = cli_main(["dry-run", "--limits", str(limits), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2
    assert (
        f"limits file '{limits}': watchdog.stall_limit_ms.actuator = 250 ms must be below the actuator's own "
        "communication timeout (200 ms in the register file" in err
    )


@pytest.mark.parametrize("kind", ["a file", "under /proc"])
def test_an_unusable_output_folder_fails_in_under_a_second_before_planning(tmp_path, capsys, kind):
    out = tmp_path / "taken"
    if kind == "a file":
        out.write_text("not a folder")
    else:
        out = "/proc/grindcell-dry-run"
    t0 = time.monotonic()
    rc = cli_main(["dry-run", "--episode", "--out", str(out)])
    elapsed = time.monotonic() - t0
    err = capsys.readouterr().err
    assert rc == 2 and elapsed < 1.0
    why = "is a file, not a folder" if kind == "a file" else "cannot be created"
    assert f"grindcell dry-run: error: --out '{out}' {why}" in err and "planning" not in err


def test_a_killed_runs_temporary_files_are_removed_from_the_output_folder(tmp_path):
    dead = 2**22 + 12345  # above the default pid_max: no such process
    stale = [
        tmp_path / f".dry_run.h5.{dead}.tmp",  # as earlier versions named them
        tmp_path / f".report.json.{dead}.tmp",
        tmp_path / f".dry_run.h5.{dead}.0123abcd.tmp.h5",  # as models.outputs.temp_path names them
    ]
    live = tmp_path / f".dry_run.h5.{os.getpid()}.tmp"
    for p in (*stale, live):
        p.write_text("partial")
    prepare_out_dir(tmp_path, "--out")
    assert not any(p.exists() for p in stale) and live.exists()
