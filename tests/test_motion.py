"""Motion of a zone pass: IK reaches every commanded pose, the cell tracks it, the feed is Ms."""

import dataclasses

import numpy as np
import pytest

from cell.episode_config import EpisodeConfig, RegionSpec
from cell.episode_plan import plan_episode
from cell.loop import CellLoop
from cell.plant import CellPlant
from cell.scene import SceneConfig, build_scene
from controllers.ik import IKConfig, target_rotation
from controllers.raster import RasterConfig
from controllers.robot_model import controller_model
from controllers.timing import TimingConfig, time_path

SMALL = RegionSpec("S", "TR-48", 0.8, 240, (1.05, 1.15), axial_mm=(-40.0, 0.0), arc_mm=(-60.0, -20.0), patches=1)
POSITION_LIMIT_MM = 0.5
ANGLE_LIMIT_DEG = 0.5
FEED_LIMIT = 0.02


class PoseProbe:
    """Keeps the tool pose the plant reached at every control step."""

    def __init__(self):
        self.pos, self.rot = [], []

    def observe(self, plant: CellPlant) -> None:
        self.pos.append(np.array(plant.tcp_pos))
        self.rot.append(np.array(plant.tcp_rot).reshape(3, 3))


@pytest.fixture(scope="module")
def planned():
    cfg = EpisodeConfig(seed=3, regions=(SMALL,), max_passes=1, cabin_vertices=12_000, raster_phases=1)
    scene = build_scene(dataclasses.replace(SceneConfig(), min_vertices=cfg.cabin_vertices))
    robot = controller_model()
    plan = plan_episode(scene, robot, cfg, np.random.default_rng(cfg.seed))
    return scene, robot, plan


@pytest.fixture(scope="module", params=[(40.0, 400.0, 8.0), (65.0, 600.0, 2.0)], ids=["40N-8mm_s", "65N-2mm_s"])
def grinding_pass(planned, request):
    """One pass of the zone at (F, Rs, Ms), the tool pose logged every step."""
    force, rpm, feed = request.param
    scene, robot, plan = planned
    z = plan.zones[0]
    plant = CellPlant(scene)
    plant.reset(plan.q_home)
    tp = time_path(z.path, z.q, feed, robot.velocity_limit, q_start=plant.q_arm.copy(), cfg=TimingConfig(plant.dt))
    probe = PoseProbe()
    loop = CellLoop(plant, robot, removal=probe)
    loop.spindle.set_speed(rpm)
    loop.run(tp.q, tp.dq, force_n=force, force_scale=tp.force_scale)
    return tp, feed, np.array(probe.pos), np.array(probe.rot)


def _on_lines(tp):
    """Samples on the raster lines proper: line sections less their lead-in and lead-out."""
    lead_mm = RasterConfig().lead_mm
    keep = np.zeros(len(tp.t_s), dtype=bool)
    for ln in np.unique(tp.line[tp.on_line]):
        k = tp.on_line & (tp.line == ln)
        keep |= k & (tp.s_mm >= lead_mm) & (tp.s_mm <= tp.s_mm[k].max() - lead_mm)
    return keep


def _reference_poses(robot, q, stroke_m):
    rot, pos = zip(*(robot.frame_pose(robot.full_q(qi, stroke_m)) for qi in q))
    return np.array(rot), np.array(pos)


def test_ik_reaches_every_commanded_waypoint_pose(planned):
    scene, robot, plan = planned
    z = plan.zones[0]
    pos = scene.to_world_m(z.path.points_mm)
    nrm = z.path.normals @ scene.rotation.T
    xax = z.path.x_axes @ scene.rotation.T
    rot, reached = _reference_poses(robot, z.q, IKConfig().stroke_m)
    err_mm = 1e3 * np.linalg.norm(reached - pos, axis=1)
    want = np.array([target_rotation(n, x) for n, x in zip(nrm, xax)])
    cos = (np.einsum("kij,kij->k", rot, want) - 1.0) / 2.0
    err_deg = np.rad2deg(np.arccos(np.clip(cos, -1.0, 1.0)))
    assert len(z.q) > 50
    assert err_mm.max() < POSITION_LIMIT_MM, f"worst waypoint {err_mm.argmax()}: {err_mm.max():.3f} mm"
    assert err_deg.max() < ANGLE_LIMIT_DEG, f"worst waypoint {err_deg.argmax()}: {err_deg.max():.3f} deg"


def test_the_cell_tracks_every_commanded_pose_on_the_lines(planned, grinding_pass):
    """Across the tool axis (the force loop sets the carriage along it) and in orientation.

    On the leads, where the disc touches down and lifts off outside the zone, the tool swings
    sideways by up to about 2.3 mm for a few tenths of a second; the lines themselves are
    held to a few hundredths of a millimetre.
    """
    _, robot, _ = planned
    tp, _, pos, rot = grinding_pass
    ref_rot, ref_pos = _reference_poses(robot, tp.q, IKConfig().stroke_m)
    on = _on_lines(tp)
    d = pos[on] - ref_pos[on]
    axis = ref_rot[on][:, :, 2]
    across = d - np.einsum("ki,ki->k", d, axis)[:, None] * axis
    err_mm = 1e3 * np.linalg.norm(across, axis=1)
    cos = (np.einsum("kij,kij->k", rot[on], ref_rot[on]) - 1.0) / 2.0
    err_deg = np.rad2deg(np.arccos(np.clip(cos, -1.0, 1.0)))
    assert on.sum() > 1000
    assert err_mm.max() < POSITION_LIMIT_MM, f"p50 {np.median(err_mm):.3f}, max {err_mm.max():.3f} mm"
    assert err_deg.max() < ANGLE_LIMIT_DEG, f"p50 {np.median(err_deg):.3f}, max {err_deg.max():.3f} deg"


def test_feed_along_every_line_is_the_commanded_speed(planned, grinding_pass):
    """Planned (reference kinematics) and reached (simulated tool) speed on each line's cruise."""
    _, robot, _ = planned
    tp, feed, pos, _ = grinding_pass
    _, ref_pos = _reference_poses(robot, tp.q, IKConfig().stroke_m)
    dt = tp.t_s[1] - tp.t_s[0]
    cruise = _on_lines(tp)
    lines = [ln for ln in np.unique(tp.line[cruise]) if ln >= 0]
    assert len(lines) >= 2
    for ln in lines:
        k = np.flatnonzero(cruise & (tp.line == ln))[:-1]
        np.testing.assert_allclose(tp.feed_mm_s[k], feed, rtol=1e-9)  # ruckig cruises at Ms over the line
        for name, p in (("planned", ref_pos), ("reached", pos)):
            speed = 1e3 * np.linalg.norm(p[k + 1] - p[k], axis=1) / dt
            assert abs(speed.mean() / feed - 1.0) < FEED_LIMIT, f"line {ln} {name}: {speed.mean():.3f} mm/s"
