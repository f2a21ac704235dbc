"""Episode recordings: round trip, atomic write, and clear errors for bad files."""

import h5py
import numpy as np
import pytest

from cell.recording import PASS_FIELDS, VERSION, Recording, load_recording
from cell.summary import format_summary, zone_summary
from models.errors import RecordingError


def _recording():
    v = np.random.default_rng(0).uniform(0, 100, (50, 3)).astype(np.float32)
    zone = np.repeat([0, 1], 25)
    target = np.full(50, 1.0, dtype=np.float32)
    rec = Recording(
        {"seed": 3, "config": {"a": 1}},
        {"vertices_mm": v, "faces": np.zeros((0, 3), np.int32), "zone": zone, "target_mm": target},
        np.full(50, 1.3),
    )
    rec.gauge = {"vertex": np.array([0, 5, 30, 40]), "zone": np.array([0, 0, 1, 1])}
    row = dict.fromkeys((f for f in PASS_FIELDS if f not in ("zone", "pass_index")), 1.0)
    rec.add_pass({**row, "zone": 0, "pass_index": 0}, np.full(50, 1.02))
    rec.add_pass({**row, "zone": 1, "pass_index": 0}, np.where(zone == 1, 0.99, 1.02))
    rec.add_signals(
        time_s=np.arange(3.0),
        q=np.zeros((3, 6)),
        force_command_n=np.ones(3),
        force_measured_n=np.ones(3),
        contact_force_n=np.ones(3),
        spindle_rad_s=np.ones(3),
        tcp_m=np.zeros((3, 3)),
        pass_row=np.zeros(3),
    )
    rec.event("sandpaper_change", 1.0, 0, "usage limit")
    return rec


def test_recording_round_trip(tmp_path):
    path = _recording().save(tmp_path / "ep.h5")
    rec = load_recording(path)
    assert rec.attrs["seed"] == 3 and rec.attrs["version"] == VERSION
    assert rec.after_pass_mm.shape == (2, 50) and rec.passes["zone"].tolist() == [0.0, 1.0]
    assert rec.events[0]["kind"] == "sandpaper_change"
    assert not list(tmp_path.glob(".*tmp"))  # the temporary file was renamed away
    rows = zone_summary(rec)
    assert [r["overground"] for r in rows] == [False, True]
    assert rows[0]["in_band"] == 1.0 and rows[0]["mean_abs_dev_mm"] == pytest.approx(0.02, abs=1e-6)
    assert "1 of 2 zones over-ground, 0 held" in format_summary(rows)


def test_a_zone_the_stop_rule_held_is_flagged_in_its_summary_row():
    rec = _recording()
    rec.event("held", 2.0, 0, "gauge reading 1 4.0 um above target, reading 0 6.0 um above the band")
    rows = zone_summary(rec.as_loaded())
    assert [r["held"] for r in rows] == [True, False]
    assert "| no (held) |" in format_summary(rows) and "1 held" in format_summary(rows)


def test_missing_truncated_and_foreign_recordings_are_named(tmp_path):
    with pytest.raises(RecordingError, match="does not exist"):
        load_recording(tmp_path / "none.h5")
    path = _recording().save(tmp_path / "ep.h5")
    data = path.read_bytes()
    (tmp_path / "cut.h5").write_bytes(data[: len(data) // 3])
    with pytest.raises(RecordingError, match="truncated"):
        load_recording(tmp_path / "cut.h5")
    with h5py.File(path, "a") as f:
        f.attrs["version"] = 99
    with pytest.raises(RecordingError, match="has recording version 99; this grindcell reads version 1"):
        load_recording(path)
