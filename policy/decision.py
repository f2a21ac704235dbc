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
from policy.shield import SUFFIX as SHIELD_SUFFIX
from policy.shield import ShieldedPolicy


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


def split_shield(spec: str) -> tuple[str, bool]:
    """``(base, shielded)`` of a decision spec: ``"maml-ppo-be+shield"`` is ``("maml-ppo-be", True)``."""
    if spec.endswith(SHIELD_SUFFIX):
        return spec[: -len(SHIELD_SUFFIX)], True
    return spec, False


def resolve_decision(spec: str) -> str:
    """The checkpoint path a shipped name stands for (``+shield`` kept), or ``spec`` itself (path, model-based)."""
    base, shielded = split_shield(spec)
    return (str(SHIPPED[base]) if base in SHIPPED else base) + (SHIELD_SUFFIX if shielded else "")


def check_decision(spec: str) -> str:
    """``spec`` if it names a decision maker, else ConfigError listing what is allowed.

    Allowed: ``model-based``, a shipped name or an existing checkpoint file, the last two also
    with ``+shield`` (policy.shield).
    """
    base, _ = split_shield(spec)
    if spec == "model-based" or base in SHIPPED or Path(base).is_file():
        return spec
    names = ", ".join(repr(n) for n in ("model-based", *SHIPPED, *(f"{n}{SHIELD_SUFFIX}" for n in SHIPPED)))
    allowed = f"{names} or an existing checkpoint file (CHECKPOINT or CHECKPOINT{SHIELD_SUFFIX})"
    raise ConfigError(f"decision maker {spec!r} is not one of {allowed}")


def load_decision_maker(spec: str) -> DecisionMaker:
    """A decision maker from ``"model-based"``, a shipped name (``SHIPPED``) or a checkpoint path.

    Args:
        spec: ``"model-based"``, ``"maml-ppo-be"`` (the shipped checkpoint) or the path of a
            ``checkpoint.pt`` written by ``policy.train``; either with ``+shield`` appended puts
            the learned policy behind the model-based shield (policy.shield).

    Returns:
        The decision maker.
    """
    if spec == "model-based":
        return ModelBasedController()
    check_decision(spec)
    from policy.train import load_learner  # torch and the learners load only when a checkpoint is asked for

    base, shielded = split_shield(resolve_decision(spec))
    learned = load_learner(base)
    return ShieldedPolicy(learned) if shielded else learned
