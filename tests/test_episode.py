"""Full-cell episodes: a short one runs end to end, reproducibly, and bad plans fail before motion."""

import dataclasses
import json
import re
import types

import numpy as np
import pytest

from cell.episode import Episode
from cell.episode_config import EpisodeConfig, RegionSpec, load_episode_config
from cell.recording import load_recording
from cell.surface_summary import stored_summary
from models.errors import ConfigError, UnreachablePose

SMALL = RegionSpec("S", "TR-48", 0.8, 240, (1.05, 1.15), axial_mm=(-40.0, 0.0), arc_mm=(-60.0, -20.0), patches=1)


def _config(tmp_path, **kw):
    base = EpisodeConfig(seed=7, regions=(SMALL,), max_passes=2, cabin_vertices=12_000, out_dir=str(tmp_path))
    return dataclasses.replace(base, **kw)


@pytest.fixture(scope="module")
def short_episode(tmp_path_factory):
    out = tmp_path_factory.mktemp("ep")
    ep = Episode(_config(out), progress=False)
    return ep, ep.run()


def test_short_episode_writes_recording_summary_and_plots(short_episode):
    _, result = short_episode
    rec = load_recording(result.recording)
    assert result.summary.exists() and all(p.exists() and p.stat().st_size > 1000 for p in result.plots)
    assert len(rec.passes["zone"]) >= 1
    assert np.all(np.isfinite(rec.after_pass_mm))
    assert np.all(np.isfinite(rec.signals["contact_force_n"]))
    assert rec.attrs["seed"] == 7
    removed = rec.initial_mm - rec.after_pass_mm[-1]
    assert removed.max() > 0.005 and removed.min() >= 0.0  # the cell ground the zone, nothing grew back


def test_short_episode_writes_the_whole_surface_summary(short_episode):
    _, result = short_episode
    data = json.loads(result.summary_json.read_text())
    rec = load_recording(result.recording)
    keys = ("area_in_band", "area_below_target", "area_above_band", "gauge_points_in_band")
    assert all(0.0 <= data[k] <= 1.0 for k in keys)
    assert data["area_in_band"] + data["area_below_target"] + data["area_above_band"] == pytest.approx(1.0)
    assert data["worst_below_target_mm"] >= 0.0 and data["wall_time_s"] > 0.0
    assert data["passes"] == len(rec.passes["zone"]) and data["zones"] == len(np.unique(rec.gauge["zone"]))
    assert [r["region"] for r in data["regions"]] == ["S"]
    assert data["coated_vertices"] == int(np.isfinite(rec.mesh["target_mm"]).sum())
    assert stored_summary(rec) == data  # the recording keeps the same figures
    assert rec.mesh["uv_mm"].shape == (len(rec.initial_mm), 2)
    assert "of the area in band" in result.summary.read_text()


def test_force_holds_the_command_while_grinding(short_episode):
    _, result = short_episode
    rec = load_recording(result.recording)
    cmd, meas = rec.signals["force_command_n"], rec.signals["contact_force_n"]
    full = cmd >= 0.999 * np.max(cmd)
    err = meas[full][50:] - cmd[full][50:]  # after the touch-down transient
    assert np.abs(np.median(err)) < 1.0


def test_same_seed_gives_an_identical_recording(short_episode, tmp_path):
    _, first = short_episode
    again = Episode(_config(tmp_path), progress=False).run()
    a, b = load_recording(first.recording), load_recording(again.recording)
    np.testing.assert_array_equal(a.after_pass_mm, b.after_pass_mm)
    for k in a.passes:
        np.testing.assert_array_equal(a.passes[k], b.passes[k])
    np.testing.assert_array_equal(a.signals["q"], b.signals["q"])


def test_unreachable_zone_fails_before_motion_naming_zone_line_and_position(tmp_path):
    pattern = r"^zone 0, line -?\d+, waypoint \d+ at \(-?\d+\.\d, -?\d+\.\d, -?\d+\.\d\) mm: "
    place = r".*; zone 0 covers axial -?\d+ to -?\d+ mm, arc -?\d+ to -?\d+ mm \(the waypoint is in the cell's frame\)"
    with pytest.raises(UnreachablePose, match=pattern + place):
        Episode(_config(tmp_path, cabin_apex_m=(1.4, 0.0, 0.05)), progress=False)  # beyond the arm's reach


def test_shipped_default_episode_config_is_valid():
    cfg = load_episode_config()
    assert len(cfg.regions) >= 2 and len({r.coating for r in cfg.regions}) >= 2


def test_bad_episode_value_is_named(tmp_path):
    path = tmp_path / "ep.toml"
    path.write_text(
        "[episode]\nmax_passes = 0\n[[region]]\nname='a'\ncoating='TR-48'\ntarget_mm=0.8\ngrit=240\n"
        "thickness_mm=[1.0, 1.2]\naxial_mm=[0.0, 40.0]\narc_mm=[0.0, 40.0]\n"
    )
    allowed = r"allowed: a whole number in \[1, 200\]$"
    msg = rf"^episode file {re.escape(repr(str(path)))}: episode.max_passes = 0 is out of range; {allowed}"
    with pytest.raises(ConfigError, match=msg):
        load_episode_config(path)


def test_live_viewer_follows_a_running_episode(tmp_path):
    import socket

    from cell.viewer import LiveViewer

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    ep = Episode(_config(tmp_path, max_passes=1), progress=False)
    live = LiveViewer(ep.scene, ep.plan.target_mm, ep.field.zone, port=port)
    ep.live = live
    try:
        ep.run()
        assert live.pushes >= 3  # pushed at up to 10 Hz of wall time while the pass runs (seconds)
    finally:
        live.close()


def test_overground_event_names_what_tripped_it():
    """A zone stopped by one low reading says which reading and where the mean was."""
    region = types.SimpleNamespace(target_mm=1.0)
    text = Episode.overground_text(region, np.array([1.03, 0.995, 1.02]))
    assert text == "gauge reading 1 5.0 um below target (measured mean 15.0 um above it)"
    assert Episode.overground_text(region, np.array([0.996, 1.0])) == "measured mean 2.0 um below target"


def test_short_episode_runs_with_a_learned_decision_maker(tmp_path):
    """A trained checkpoint drives the cell through the decision bridge on the gauge's state."""
    from policy.maml_ppo_be import MAMLPPOBEConfig
    from policy.tasks import training_tasks
    from policy.train import train

    tiny = MAMLPPOBEConfig(total_steps=120, meta_batch_tasks=1, task_samples=10, test_samples=10, task_envs=2)
    run = train("maml-ppo-be", tiny, tmp_path / "run", seed=1, tasks=training_tasks()[:2], progress=False)
    ep = Episode(_config(tmp_path / "ep", decision=str(run.checkpoint), max_passes=1), progress=False)
    result = ep.run()
    assert result.recording.is_file() and len(result.rows) == len(ep.plan.zones)
    assert [dm.name for dm in ep.bridge.bound()] == ["maml-ppo-be"] * len(ep.plan.regions)
