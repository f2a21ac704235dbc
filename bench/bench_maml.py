"""Wall time of MAML-PPO-BE meta-training on the 24 training tasks, of few-shot adaptation, and of a cold load.

The cold load is a fresh Python process that imports grindcell, loads the shipped checkpoint
(``--decision maml-ppo-be``, assets/policies/) and acts on one observation: its whole wall time
(``shipped_cold_process_s``), the part after the imports of torch and the learners
(``shipped_load_act_s``: reading the file, building the networks, one action; issue 14's
bound: 1 s) and, as a peer in the same run, a fresh process that only imports torch
(``peer_import_torch_s``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from policy.env import learner_env_config, zone_env_factory
from policy.maml_ppo_be import MAMLPPOBEConfig
from policy.tasks import test_tasks, training_tasks
from policy.train import load_learner, train

COLD = """
import time
t0 = time.perf_counter()
import numpy as np
from policy.decision import load_decision_maker
import policy.train  # torch and the learners: the imports
t1 = time.perf_counter()
dm = load_decision_maker("maml-ppo-be")
dm.act(np.ones((1, dm.obs_dim), np.float32))
t2 = time.perf_counter()
print(t2 - t0, t2 - t1)
"""
PEER = "import time; t0 = time.perf_counter(); import torch; print(time.perf_counter() - t0)"


def cold_load_s() -> dict[str, float]:
    """Wall times of the shipped checkpoint's cold load in a fresh process, and of a torch-only peer [s]."""
    root = Path(__file__).resolve().parent.parent

    def run(code: str) -> list[float]:
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root, check=True)
        return [float(x) for x in out.stdout.split()]

    total, load = run(COLD)
    (torch_s,) = run(PEER)
    return {
        "shipped_cold_process_s": round(total, 3),
        "shipped_load_act_s": round(load, 3),
        "peer_import_torch_s": round(torch_s, 3),
    }


def main(argv: list[str] | None = None) -> dict:
    """Run the benchmark; print progress lines and, last, one JSON object."""
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument(
        "--total-steps",
        type=int,
        default=MAMLPPOBEConfig.total_steps,
        help="meta-training env steps (default: the config's)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    p.add_argument(
        "--checkpoint", default=None, help="time only the adaptation of this trained checkpoint (no meta-training)"
    )
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    meta_s, iterations = float("nan"), 0
    if args.checkpoint:
        learner = load_learner(args.checkpoint)
        cfg = learner.cfg
    else:
        cfg = MAMLPPOBEConfig(total_steps=args.total_steps)
    factory = zone_env_factory(learner_env_config(cfg))
    if not args.checkpoint:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            run = train(
                "maml-ppo-be",
                cfg,
                tmp,
                seed=args.seed,
                tasks=training_tasks(args.seed),
                env_factory=factory,
                checkpoint_every=50,
                progress=False,
            )
            meta_s = time.perf_counter() - t0
        learner, iterations = run.learner, run.iterations
    adapt_s = []
    for i, task in enumerate(test_tasks(args.seed)):
        env = factory([task], cfg.task_envs, 100 + i)
        state = learner.state_dict()
        t0 = time.perf_counter()
        learner.adapt(env, max_samples=cfg.adapt_samples)
        adapt_s.append(time.perf_counter() - t0)
        learner.load_state_dict(state)
    result = {
        "meta_train_wall_s": round(meta_s, 2),
        "meta_iterations": iterations,
        "meta_train_env_steps": learner.num_timesteps,
        "meta_iteration_wall_ms": round(1e3 * meta_s / max(1, iterations), 2),
        "adapt_wall_s_max": round(max(adapt_s), 4),
        "adapt_wall_s_mean": round(sum(adapt_s) / len(adapt_s), 4),
        "adapt_samples": cfg.adapt_samples,
        **cold_load_s(),
        "meta_train_goal_s": 900,
        "adapt_goal_s": 5,
        "torch_threads": args.threads,
    }
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
