"""Wrappers that record what the report needs: training episodes (learning curves) and evaluated zones."""

from __future__ import annotations

import copy

import numpy as np


class RecordingEnv:
    """A batched env that logs every finished episode: (transitions so far, return, |mean d|, in band)."""

    def __init__(self, env) -> None:
        self.env, self.records, self.transitions = env, [], 0

    def __getattr__(self, name):
        if name.startswith("__") or name in ("env", "records", "transitions"):
            raise AttributeError(name)
        return getattr(self.env, name)

    def reset(self, *args, **kwargs):
        """Reset the wrapped env."""
        return self.env.reset(*args, **kwargs)

    def step(self, actions):
        """Step the wrapped env and log the episodes it finished."""
        out = self.env.step(actions)
        self.transitions += int(self.env.num_envs)
        ep = out[4].get("episode")
        if ep is not None:
            for j in range(len(ep["env"])):
                dev = abs(float(ep["mean_deviation_mm"][j]))
                self.records.append((self.transitions, float(ep["return"][j]), dev, float(ep["points_in_band"][j])))
        return out


class Recorder:
    """Wraps a decision maker so that ``evaluate`` also yields each evaluated zone's raw results.

    ``evaluate`` deep-copies its decision maker per task; the copy shares ``sink``, so the zones
    of every task end up in one list (the first zone of each env, as ``run_zones`` counts).
    """

    def __init__(self, inner, sink: list | None = None) -> None:
        self.inner, self.sink = inner, sink if sink is not None else []
        self.name, self.aim_mm = getattr(inner, "name", "dm"), getattr(inner, "aim_mm", None)
        self._seen = np.zeros(0, bool)

    def __deepcopy__(self, memo):
        return Recorder(copy.deepcopy(self.inner, memo), self.sink)

    def bind(self, env) -> None:
        """Bind the inner decision maker and start counting first zones."""
        self._seen = np.zeros(int(env.num_envs), bool)
        if hasattr(self.inner, "bind"):
            self.inner.bind(env)

    def act(self, obs, info=None):
        """The inner decision maker's actions."""
        return self.inner.act(obs)

    def observe(self, actions, next_obs, terminated, truncated, info) -> None:
        """Pass the outcome on and keep the first finished zone of each env."""
        self.inner.observe(actions, next_obs, terminated, truncated, info)
        ep = info.get("episode")
        for j, i in enumerate(np.asarray(ep["env"]) if ep is not None else []):
            if not self._seen[i]:
                self._seen[i] = True
                self.sink.append(
                    {k: np.asarray(ep[k][j]).tolist() for k in ("point_deviation_mm", "passes", "success")}
                )

    def adapt(self, env, max_samples=50, steps=None) -> dict:
        """The inner decision maker's adaptation."""
        return self.inner.adapt(env, max_samples, steps)
