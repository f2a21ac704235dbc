"""The compiled control cycle against the Python path through the hardware boundary."""

from __future__ import annotations

import numpy as np
import pytest

from cell import fast_cycle
from cell.loop import CellLoop, sweep_reference
from cell.plant import CellPlant
from cell.removal_hook import RemovalInLoop
from cell.scene import SceneConfig, build_scene
from controllers.robot_model import controller_model
from models.catalogue import default_catalogue
from models.field import ThicknessField
from models.sandpaper import SandpaperState

Q_GUESS = np.array([0.0, -1.6, 1.6, -1.6, -1.57, 0.0])

pytestmark = pytest.mark.skipif(not fast_cycle.available(), reason="MuJoCo's C library not found beside the module")


@pytest.fixture(scope="module")
def cell():
    scene = build_scene(SceneConfig(visual_mesh=False))
    return scene, CellPlant(scene), controller_model()


def _pass(cell, compiled: bool, removal: bool):
    """One pass as an episode runs it: touch-down, a 60 mm line, force ramp and spindle trim; two runs in a row."""
    scene, plant, robot = cell
    start = np.asarray(scene.config.apex_m) + np.array([-0.03, 0.0, 0.0])
    q_ref, v_ref, q0, line = sweep_reference(plant, robot, start, [1, 0, 0], 0.06, 0.008, 45.0, Q_GUESS)
    n = len(q_ref)
    scale = np.clip(np.arange(n) / 300.0, 0.0, 1.0)
    scale[-200:] = np.linspace(1.0, 0.0, 200)  # lift-off: the segment closes on the force drop
    trim = 1.0 + 0.3 * np.sin(np.arange(n) / 400.0) ** 2
    plant.reset(q0)
    field = ThicknessField.from_mesh(scene.mesh_mm, 2.0)
    cat = default_catalogue()
    hook = None
    if removal:
        hook = RemovalInLoop(
            scene,
            field,
            1e-4,
            1.0,
            paper=SandpaperState(240),
            sandpaper=cat.sandpaper(240),
            coating=cat.coating("TR-48"),
        )
    loop = CellLoop(plant, robot, removal=hook, compiled=compiled)
    assert loop.compiled == compiled
    loop.spindle.set_speed(400.0)
    first = loop.run(q_ref[:line], v_ref[:line], force_n=45.0, force_scale=scale[:line], spindle_scale=trim[:line])
    loop.spindle.set_speed(400.0)  # a trimmed run leaves its last speed commanded
    second = loop.run(q_ref[line:], v_ref[line:], force_scale=scale[line:], spindle_scale=trim[line:])
    state = (
        plant.data.qpos.copy(),
        plant.data.qvel.copy(),
        loop.joint.integral.copy(),
        loop.force.state.copy(),
        loop.spindle.state.copy(),
        plant.steps_since_refresh,
        plant.plane.vertex,
    )
    return first, second, field.thickness_mm.copy(), hook, state


@pytest.mark.parametrize("removal", [False, True])
def test_the_compiled_cycle_reproduces_the_python_path_to_the_last_bit(cell, removal):
    fast = _pass(cell, True, removal)
    slow = _pass(cell, False, removal)
    for a, b in zip(fast[:2], slow[:2]):
        for name in a.__dataclass_fields__:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert fast[1].contact_force_n.max() > 30.0  # the pass pressed: the comparison covers contact
    np.testing.assert_array_equal(fast[2], slow[2])
    for a, b in zip(fast[4], slow[4]):
        np.testing.assert_array_equal(a, b)
    if removal:
        hf, hs = fast[3], slow[3]
        assert hf.segments == hs.segments > 20
        assert (hf.removed_mm3, hf.work_kj, hf.contact_s) == (hs.removed_mm3, hs.work_kj, hs.contact_s)
        assert hf.removed_mm3 > 0.0
        assert hf.paper == hs.paper
        np.testing.assert_array_equal(hf.segment, hs.segment)


def test_a_step_observer_other_than_the_removal_hook_is_called_every_step(cell):
    scene, plant, robot = cell

    class Count:
        steps = 0

        def observe(self, plant) -> None:
            self.steps += 1

    start = np.asarray(scene.config.apex_m)
    q_ref, v_ref, q0, _ = sweep_reference(plant, robot, start, [1, 0, 0], 0.01, 0.01, 30.0, Q_GUESS)
    plant.reset(q0)
    probe = Count()
    loop = CellLoop(plant, robot, removal=probe)
    loop.spindle.set_speed(300.0)
    loop.run(q_ref, v_ref, force_n=30.0)
    assert probe.steps == len(q_ref)
