"""Pluggable joint twins behind the arm emulator: a first-order servo, or the MuJoCo plant."""

from __future__ import annotations

import argparse
import importlib
import re
from typing import Protocol

import numpy as np

from models.errors import ConfigError
from models.schema import Name


class JointTwin(Protocol):
    """The digital twin of the arm's joint servo loop.

    The hook: anything that satisfies ``JointTwin`` can back the arm emulator. Pass
    ``--twin package.module:factory`` to the emulator; ``factory(q0)`` must return the twin.
    ``--twin mujoco`` is the MuJoCo plant (``mujoco_twin.MujocoJointTwin``): the cell's
    ``CellPlant`` driven by the cell's ``JointController`` through the plant's hardware
    boundary (as in ``cell.loop.CellLoop``), one command = ``dt`` of plant time, so the
    emulator serves the plant at wall-clock pace.
    """

    q: np.ndarray
    """Joint positions (6,) [rad]."""
    qd: np.ndarray
    """Joint velocities (6,) [rad/s]."""

    def step(self, q_ref: np.ndarray, qd_ff: np.ndarray, dt: float) -> None:
        """Advance the twin by ``dt`` [s] towards references ``q_ref`` [rad], ``qd_ff`` [rad/s]."""
        ...


class FirstOrderJointTwin:
    """Each joint tracks its reference as a velocity-limited first-order servo.

    ``qd = clip((q_ref - q) / tau + qd_ff, -qd_max, qd_max)``, integrated with sub-steps of
    at most 1 ms, so a late command does not make the twin jump.
    """

    def __init__(self, q0, tau_s: float = 0.01, qd_max_rad_s: float = 3.14):
        """Build the twin.

        Args:
            q0: Initial joint positions (6,) [rad].
            tau_s: Servo time constant [s].
            qd_max_rad_s: Joint speed limit [rad/s].
        """
        self.q = np.array(q0, dtype=float)
        if self.q.shape != (6,) or not np.all(np.isfinite(self.q)):
            raise ConfigError(f"twin q0 must be 6 finite angles [rad]; got {self.q.tolist()}")
        self.qd = np.zeros(6)
        self.tau, self.qd_max = tau_s, qd_max_rad_s

    def step(self, q_ref: np.ndarray, qd_ff: np.ndarray, dt: float) -> None:
        n = max(1, int(np.ceil(dt / 1e-3)))
        h = dt / n
        for _ in range(n):
            self.qd = np.clip((q_ref - self.q) / self.tau + qd_ff, -self.qd_max, self.qd_max)
            self.q = self.q + self.qd * h


TWIN_FACTORY = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*$")
"""A twin factory named ``package.module:function``."""


def twin_spec(text: str) -> str:
    """argparse type of ``--twin``: ``first-order``, ``mujoco`` or ``package.module:factory``.

    The form is checked when the arguments are read; whether the factory imports, when the twin
    is made (``make_twin``).
    """
    if text in ("first-order", "mujoco") or TWIN_FACTORY.match(text):
        return text
    raise argparse.ArgumentTypeError(
        f"{text!r} is not a twin; allowed: 'first-order', 'mujoco' or 'package.module:factory'"
    )


twin_spec.annotation = Name  # what the value is checked against (tests read it)


def make_twin(spec: str, q0) -> JointTwin:
    """Build the twin named by ``spec``: ``first-order``, ``mujoco`` or ``module:factory``.

    Args:
        spec: Twin selector.
        q0: Initial joint positions (6,) [rad].
    """
    if spec == "first-order":
        return FirstOrderJointTwin(q0)
    if spec == "mujoco":
        spec = "cell.dry_run.emulators.mujoco_twin:mujoco_twin"
    mod_name, _, attr = spec.partition(":")
    if not attr:
        raise ConfigError(f"twin {spec!r} must be 'first-order', 'mujoco' or 'package.module:factory'")
    try:
        factory = getattr(importlib.import_module(mod_name), attr)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"cannot load twin factory {spec!r}: {exc}") from exc
    return factory(np.asarray(q0, dtype=float))
