"""An SB3 ``VecEnv`` over a batched zone env, so that SB3 learners step the learners' own env."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv

from policy.env import OBS_BOUND


class ZoneVecEnv(VecEnv):
    """An SB3 VecEnv over a batched zone env (reset / step of (N, D) arrays, auto-reset).

    Args:
        env: Batched env with ``num_envs``, ``reset()`` and ``step(actions)`` (policy.env).
    """

    def __init__(self, env) -> None:
        self.env = env
        n = int(env.num_envs)
        obs_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (int(getattr(env, "observation_dim", 3)),), np.float32)
        super().__init__(n, obs_space, spaces.Box(-1.0, 1.0, (3,), np.float32))
        self._actions = np.zeros((n, 3), np.float32)
        self._ret, self._len = np.zeros(n), np.zeros(n, np.int64)

    def reset(self) -> np.ndarray:
        """Observations (N, D) of fresh zones."""
        self._ret[:], self._len[:] = 0.0, 0
        return np.clip(np.asarray(self.env.reset(), np.float32), -OBS_BOUND, OBS_BOUND)

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions of the next ``step_wait``."""
        self._actions = np.asarray(actions, np.float32)

    def step_wait(self):
        """One pass of every zone; SB3's (obs, rewards, dones, infos) with terminal observations."""
        obs, rew, term, trunc, info = self.env.step(self._actions)
        obs = np.clip(np.asarray(obs, np.float32), -OBS_BOUND, OBS_BOUND)
        rew = np.asarray(rew, np.float64)
        term, trunc = np.asarray(term, bool), np.asarray(trunc, bool)
        done = term | trunc
        self._ret += rew
        self._len += 1
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        if done.any():
            final = np.clip(np.asarray(info["final_obs"], np.float32), -OBS_BOUND, OBS_BOUND)
            for i in np.flatnonzero(done):
                infos[i] = {
                    "terminal_observation": final[i],
                    "TimeLimit.truncated": bool(trunc[i] and not term[i]),
                    "episode": {"r": float(self._ret[i]), "l": int(self._len[i])},
                }
            self._ret[done], self._len[done] = 0.0, 0
        return obs, rew.astype(np.float32), done, infos

    def close(self) -> None:
        """Nothing to release."""

    def get_attr(self, attr_name, indices=None):
        """The wrapped env's attribute, once per index (``render_mode`` is None)."""
        value = None if attr_name == "render_mode" else getattr(self.env, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name, value, indices=None) -> None:
        """Set an attribute of the wrapped env."""
        setattr(self.env, attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        """Call a method of the wrapped env once."""
        out = getattr(self.env, method_name)(*method_args, **method_kwargs)
        return [out for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None):
        """No gymnasium wrappers inside."""
        return [False for _ in self._get_indices(indices)]
