"""Episode files: every table, key and value is checked before any work, and the message names it."""

import dataclasses
import re

import pytest

from cell.episode_config import DEFAULT_EPISODE, EpisodeConfig, RegionSpec, load_episode_config
from models.errors import ConfigError

BASE = DEFAULT_EPISODE.read_text()


def _load(tmp_path, text: str | bytes):
    path = tmp_path / "ep.toml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return load_episode_config(path)


def _refused(tmp_path, text, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        _load(tmp_path, text)
    head = f"episode file {str(tmp_path / 'ep.toml')!r}"
    assert str(info.value) == message.replace("FILE", head)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (
            "max_passes = 16",
            "max_passes = 1.5",
            "episode.max_passes = 1.5 is not a whole number; allowed: a whole number in [1, 200]",
        ),
        ("seed = 0", "seed = -1", "episode.seed = -1 is out of range; allowed: a whole number in [0, 4294967295]"),
        (
            "grit = 600",
            "grit = 600.7",
            "region[1] (B).grit = 600.7 is not a whole number; allowed: a whole number in [180, 800]",
        ),
        (
            "axial_mm = [20.0, 180.0]",
            "axial_mm = [-inf, 80.0]",
            "region[1] (B).axial_mm[0] = -inf mm is not a finite number; allowed: a finite number in "
            "[-10000, 10000] mm",
        ),
        (
            "axial_mm = [20.0, 180.0]",
            "axial_mm = [50.0]",
            "region[1] (B).axial_mm = [50.0] has too few items; allowed: a list of 2 with low <= high, each a finite "
            "number in [-10000, 10000] mm",
        ),
        (
            "thickness_mm = [2.12, 3.37]",
            "thickness_mm = 1.8",
            "region[0] (A).thickness_mm = 1.8 mm is not a list; allowed: a list of 2 with low <= high, each a finite "
            "number in [0, 10] mm",
        ),
        ('name = "B"', "name = 7", "region[1].name = 7 is not text; allowed: non-empty text (no NUL)"),
        (
            'coating = "TR-42D"',
            'coating = "TR-50"',
            "region[1] (B).coating = 'TR-50': unknown coating 'TR-50'; known: TR-42A, TR-42D, TR-48, TR-52",
        ),
        (
            "target_mm = 1.1",
            "target_mm = 2.5",
            "region[1] (B).target_mm = 2.5 mm: the target is above the as-sprayed thickness, thickness_mm[0] = "
            "1.59 mm; allowed: target_mm <= thickness_mm[0] - 0.05 mm",
        ),
        ("wear_trim = true", "wear_trim = 1", "episode.wear_trim = 1 is not true or false; allowed: true or false"),
        (
            'out_dir = "runs/episode"',
            "out_dir = 5",
            "episode.out_dir = 5 is not text; allowed: non-empty text (no NUL)",
        ),
        (
            "[episode]",
            "[episod]",
            "[episod]: unknown top-level table; did you mean [episode]? known: [episode], [[region]]",
        ),
        (
            "k_factor_range = [0.7, 1.3]",
            "k_factor_range = [1.3, 0.7]",
            "episode.k_factor_range[1] = 0.7: the high end is below the low end 1.3; allowed: low <= high",
        ),
    ],
    ids=lambda v: v if len(v) < 30 else None,
)
def test_bad_value_is_refused_naming_table_key_value_and_range(tmp_path, old, new, message):
    assert old in BASE
    _refused(tmp_path, BASE.replace(old, new, 1), f"FILE: {message}")


def test_target_within_the_band_of_the_thickness_says_so(tmp_path):
    with pytest.raises(ConfigError, match=r"target_mm = 1\.56 mm: the target is less than the band \(0\.05 mm\) below"):
        _load(tmp_path, BASE.replace("target_mm = 1.1", "target_mm = 1.56"))


def test_misspelled_key_names_the_closest_one(tmp_path):
    with pytest.raises(ConfigError, match=r"region\[1\] \(B\)\.gritt: unknown key; did you mean 'grit'\?"):
        _load(tmp_path, BASE.replace("grit = 600", "gritt = 600"))
    with pytest.raises(ConfigError, match=r"episode\.max_pases: unknown key; did you mean 'max_passes'\?"):
        _load(tmp_path, BASE.replace("max_passes", "max_pases"))


@pytest.mark.parametrize(
    ("raw", "problem"),
    [
        (b"", "is empty"),
        (b"\x00\x01binary", "is binary (it holds NUL bytes), not TOML text"),
        ("seed = 'caf\xe9'".encode("latin-1"), "is not UTF-8 text (byte 11): a TOML file is UTF-8 text"),
        (b"[episode\n", "is not valid TOML"),
    ],
)
def test_file_that_is_not_toml_text_is_refused(tmp_path, raw, problem):
    with pytest.raises(ConfigError, match=f"^episode file .*ep.toml' {re.escape(problem)}"):
        _load(tmp_path, raw)


def test_folder_or_device_given_as_config_is_refused(tmp_path):
    with pytest.raises(ConfigError, match=r"is a folder; give a \.toml file$"):
        load_episode_config(tmp_path)
    with pytest.raises(ConfigError, match=r"is not a regular file; give a \.toml file$"):
        load_episode_config("/dev/zero")


def test_built_configs_are_checked_too():
    region = load_episode_config().regions[0]
    with pytest.raises(
        ConfigError, match=r"^region\.patches = 0 is out of range; allowed: a whole number in \[1, 20\]$"
    ):
        dataclasses.replace(region, patches=0)
    with pytest.raises(ConfigError, match=r"^region\[1\] \(A\)\.name = 'A': another region has this name"):
        EpisodeConfig(regions=(region, region))
    with pytest.raises(ConfigError, match=r"^region\.arc_mm\[1\] = -50\.0 mm: the region spans 10 mm"):
        RegionSpec("S", "TR-48", 0.8, 240, (1.05, 1.15), axial_mm=(-40.0, 0.0), arc_mm=(-60.0, -50.0))


def test_config_round_trips_through_asdict():
    cfg = load_episode_config()
    again = EpisodeConfig(
        **{**dataclasses.asdict(cfg), "regions": tuple(RegionSpec(**r) for r in dataclasses.asdict(cfg)["regions"])}
    )
    assert again == cfg
