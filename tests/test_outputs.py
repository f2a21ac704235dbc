"""Output folders: an unusable one fails before planning, seeds keep their own folders, stale temporaries go."""

import os
import time

import numpy as np
import pytest

from cell.cli import main
from cell.episode import Episode
from cell.episode_config import EpisodeConfig, RegionSpec
from cell.recording import load_recording
from models.errors import ConfigError
from models.outputs import atomic_write, prepare_out_dir, remove_stale_temps, temp_path

SMALL_TOML = """
[episode]
max_passes = 1
cabin_vertices = 12000
raster_phases = 1
out_dir = {out!r}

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
SMALL = RegionSpec("S", "TR-48", 0.8, 240, (1.05, 1.15), axial_mm=(-40.0, 0.0), arc_mm=(-60.0, -20.0), patches=1)


def _read_only_folder(tmp_path) -> str:
    if os.geteuid() != 0:
        folder = tmp_path / "read-only"
        folder.mkdir()
        folder.chmod(0o555)
        return str(folder)
    return "/sys/kernel"  # not writable even for root


@pytest.mark.parametrize("kind", ["a file", "under /proc", "read-only", "out_dir = 5"])
def test_unusable_output_folder_fails_in_under_a_second_before_planning(kind, tmp_path, capsys):
    config = tmp_path / "small.toml"
    config.write_text(SMALL_TOML.format(out=str(tmp_path / "runs")))
    argv = ["episode", str(config), "--quiet"]
    if kind == "a file":
        (tmp_path / "taken").write_text("not a folder")
        argv += ["--out", str(tmp_path / "taken")]
    elif kind == "under /proc":
        argv += ["--out", "/proc/grindcell-out"]
    elif kind == "read-only":
        argv += ["--out", _read_only_folder(tmp_path)]
    else:
        config.write_text(SMALL_TOML.format(out="x").replace("out_dir = 'x'", "out_dir = 5"))
    t0 = time.perf_counter()
    code = main(argv)
    elapsed = time.perf_counter() - t0
    out, err = capsys.readouterr()
    assert code == 2 and "planned" not in out and "Traceback" not in err
    assert elapsed < 1.0, f"{elapsed:.2f} s"
    expected = {
        "a file": "is a file, not a folder",
        "under /proc": "cannot be created",
        "read-only": "cannot be created: ",
        "out_dir = 5": "episode.out_dir = 5 is not text",
    }[kind]
    assert expected in err


def test_stale_temporaries_of_a_killed_run_are_removed_and_live_ones_kept(tmp_path):
    legacy = tmp_path / ".episode-seed0.h5.k3j9x_2a.tmp"  # what a killed run of older grindcell leaves
    dead = tmp_path / ".summary.md.999999999.0a1b2c3d.tmp.md"  # a pid no process has
    mine = temp_path(tmp_path / "deviations.png")
    user = tmp_path / ".notes.tmp"
    for f in (legacy, dead, mine, user):
        f.write_text("x")
    removed = remove_stale_temps(tmp_path)
    assert sorted(removed) == sorted([legacy, dead])
    assert mine.exists() and user.exists()


def test_a_live_temporary_whose_token_is_all_digits_is_kept(tmp_path):
    """secrets.token_hex(4) is all decimal digits about once in 43 draws; the pid must still be read as the pid."""
    mine = tmp_path / f".deviations.png.{os.getpid()}.28405865.tmp.png"
    mine.write_text("x")
    assert remove_stale_temps(tmp_path) == [] and mine.exists()


def test_atomic_write_leaves_the_old_file_when_the_writer_fails(tmp_path):
    path = atomic_write(tmp_path / "a.txt", lambda p: p.write_text("first"))

    def broken(p):
        p.write_text("half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(path, broken)
    assert path.read_text() == "first" and [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_output_folder_is_created_and_test_written(tmp_path):
    folder = prepare_out_dir(tmp_path / "a" / "b")
    assert folder.is_dir() and list(folder.iterdir()) == []
    (folder / "f").write_text("x")
    with pytest.raises(ConfigError, match=r"/f/g' cannot be used: '.*/f' is a file, not a folder$"):
        prepare_out_dir(folder / "f" / "g")
    with pytest.raises(ConfigError, match=r"^output folder '/sys/kernel' is not writable: "):
        prepare_out_dir("/sys/kernel")


def test_two_seeds_written_into_one_folder_keep_both_seeds_outputs(tmp_path):
    base = EpisodeConfig(regions=(SMALL,), max_passes=1, cabin_vertices=12_000, raster_phases=1, out_dir=str(tmp_path))
    first = Episode(base, progress=False).run()
    before = {p: p.read_bytes() for p in (first.recording, first.summary, *first.plots)}
    second = Episode(EpisodeConfig(**{**base.__dict__, "seed": 1}), progress=False).run()
    assert first.recording.parent == tmp_path / "seed0" and second.recording.parent == tmp_path / "seed1"
    assert first.recording.name == "episode-seed0.h5" and second.recording.name == "episode-seed1.h5"
    assert all(p.read_bytes() == data for p, data in before.items())  # seed 1 left seed 0's files alone
    a, b = load_recording(first.recording), load_recording(second.recording)
    assert a.attrs["seed"] == 0 and b.attrs["seed"] == 1 and a.attrs["complete"] and b.attrs["complete"]
    assert not np.array_equal(a.initial_mm, b.initial_mm)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["seed0", "seed1"]


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        (b"", "is not readable JSON"),
        (b"\x00\xff", "is not readable JSON"),
        (b"[1, 2]", "lacks config, t5, t7, wall_s"),
        (b'{"config": {"seedz": 1}, "t5": [{"a": 1}], "t7": [{"b": 1}], "wall_s": 1}', "config.seedz: unknown key"),
        (b'{"config": {"seeds": 0}, "t5": [{"a": 1}], "t7": [{"b": 1}], "wall_s": 1}', "config.seeds = 0 is out of"),
        (b'{"config": {"seeds": 1}, "t5": [], "t7": [], "wall_s": 1}', "t5 must hold one non-empty table per seed"),
        (b'{"config": {"seeds": 1}, "t5": [{"a": 1}], "t7": [{"b": {}}], "wall_s": 1}', "does not hold a report's"),
    ],
)
def test_broken_results_json_for_render_only_gives_a_clear_error(content, problem, tmp_path, capsys):
    (tmp_path / "results.json").write_bytes(content)
    assert main(["report", "--render-only", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"grindcell report: error: results file {str(tmp_path / 'results.json')!r}" in err
    assert problem in err and "Traceback" not in err
