"""Transitions per second of the batched zone MDP at batch 4096 vs the gymnasium env in a loop."""

from __future__ import annotations

import json
import time

import numpy as np

from policy.env import BatchedZoneEnv, ZoneEnv


def batched_rate(num_envs: int = 4096, steps: int = 300, seed: int = 0) -> float:
    """Transitions per second of BatchedZoneEnv stepping random actions."""
    env = BatchedZoneEnv(num_envs=num_envs, seed=seed)
    env.reset()
    actions = np.random.default_rng(seed).uniform(-1, 1, (steps, num_envs, 3)).astype(np.float32)
    t = time.perf_counter()
    for a in actions:
        env.step(a)
    return num_envs * steps / (time.perf_counter() - t)


def single_rate(steps: int = 5000, seed: int = 0) -> float:
    """Transitions per second of ZoneEnv in a plain Python loop (resets included)."""
    env = ZoneEnv(seed=seed)
    env.reset(seed=seed)
    actions = np.random.default_rng(seed).uniform(-1, 1, (steps, 3)).astype(np.float32)
    t = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t)


def main() -> None:
    """Measure both in one run (best of three) and print; the last line is one JSON object."""
    batched = max(batched_rate() for _ in range(3))
    single = max(single_rate() for _ in range(3))
    print(f"batched (4096 envs): {batched:,.0f} transitions/s")
    print(f"single gymnasium env loop: {single:,.0f} transitions/s")
    print(
        json.dumps(
            {
                "batched_transitions_per_s": batched,
                "single_transitions_per_s": single,
                "ratio_vs_single": batched / single,
            }
        )
    )


if __name__ == "__main__":
    main()
