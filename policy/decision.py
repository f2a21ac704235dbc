"""The DecisionMaker protocol that every learned policy and controller implements, and a registry.

A decision maker turns zone observations (policy.zone_state) into normalised process
parameters. ``bind`` attaches it to a batched env (a controller reads the env's public task
list, geometry and normalisers there; learned policies need nothing), ``observe`` shows it the
outcome of each pass (a controller updates its filter; learned policies ignore it) and
``adapt`` spends at most ``max_samples`` transitions of a new task on adapting to it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from models.errors import ConfigError
from policy.model_based import ModelBasedController


@runtime_checkable
class DecisionMaker(Protocol):
    """What the evaluation, the report and the cell's episode runner call."""

    name: str
    aim_mm: float | None
    """Residual above target the decision maker aims at [mm], or None if it has no explicit aim."""

    def bind(self, env: Any) -> None:
        """Attach to a batched env before acting on it."""

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        """Normalised actions (N, 3) in [-1, 1] for observations (N, obs_dim)."""

    def observe(self, actions, next_obs, terminated, truncated, info) -> None:
        """See the result of the last ``act`` (the env's step outputs)."""

    def adapt(self, env: Any, max_samples: int | None = 50, steps: int | None = None) -> dict:
        """Adapt to the task(s) of ``env`` from at most ``max_samples`` transitions."""


SHIPPED = {"maml-ppo-be": Path(__file__).resolve().parent.parent / "assets" / "policies" / "maml-ppo-be.pt"}
"""Trained decision makers shipped with grindcell, by name (``assets/policies/``; README: how each was made)."""


def resolve_decision(spec: str) -> str:
    """The checkpoint path a shipped name stands for, or ``spec`` itself (a path or ``"model-based"``)."""
    return str(SHIPPED[spec]) if spec in SHIPPED else spec


def load_decision_maker(spec: str) -> DecisionMaker:
    """A decision maker from ``"model-based"``, a shipped name (``SHIPPED``) or a checkpoint path.

    Args:
        spec: ``"model-based"``, ``"maml-ppo-be"`` (the shipped checkpoint) or the path of a
            ``checkpoint.pt`` written by ``policy.train``.

    Returns:
        The decision maker.
    """
    if spec == "model-based":
        return ModelBasedController()
    from policy.train import load_learner  # torch and the learners load only when a checkpoint is asked for

    path = resolve_decision(spec)
    if not Path(path).exists():
        names = ", ".join(["model-based", *SHIPPED])
        raise ConfigError(f"decision maker {spec!r} is neither one of {names} nor an existing checkpoint")
    return load_learner(path)
