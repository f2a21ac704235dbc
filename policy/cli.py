"""``grindcell train ALGO`` and ``grindcell evaluate``: options generated from the config dataclasses."""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import itertools
from pathlib import Path

from models.errors import ConfigError


def field_docs(cls: type) -> dict[str, str]:
    """Attribute docstrings of a dataclass and its bases (the string after each field)."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        body = ast.parse(inspect.getsource(klass)).body[0].body
        for node, nxt in itertools.pairwise(body):
            if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
                if isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant):
                    docs[node.target.id] = str(nxt.value.value).strip()
    return docs


def add_config_options(parser: argparse.ArgumentParser, cls: type) -> None:
    """One ``--field-name`` option per dataclass field, with its docstring and default."""
    docs = field_docs(cls)
    for f in dataclasses.fields(cls):
        flag = "--" + f.name.replace("_", "-")
        default = f.default
        help_text = docs.get(f.name, "")
        if isinstance(default, bool):
            parser.add_argument(
                flag, dest=f.name, action=argparse.BooleanOptionalAction, default=default, help=help_text
            )
        else:
            parser.add_argument(flag, dest=f.name, type=type(default), default=default, help=help_text)


def config_from_args(cls: type, args: argparse.Namespace):
    """The dataclass built from the parsed options."""
    return cls(**{f.name: getattr(args, f.name) for f in dataclasses.fields(cls)})


def resolve_tasks(spec: str, seed: int):
    """``train`` (24 tasks), ``test`` (5 tasks), a shipped task file by name, or a TOML task file."""
    from policy.tasks import TASK_DIR, load_tasks, test_tasks, training_tasks

    if spec == "train":
        return training_tasks(seed)
    if spec == "test":
        return test_tasks(seed)
    if Path(spec).suffix == ".toml":
        return load_tasks(spec)
    shipped = sorted(p.stem for p in TASK_DIR.glob("*.toml"))
    if spec in shipped:
        return load_tasks(TASK_DIR / f"{spec}.toml")
    raise ConfigError(f"tasks {spec!r} must be 'train', 'test', one of {', '.join(shipped)} or a .toml task file")


def _one_thread() -> None:
    """Small networks on a shared 2-core machine: one torch thread is faster and fair."""
    import torch

    torch.set_num_threads(1)


def _train(args: argparse.Namespace) -> int:
    from policy.train import ALGORITHMS, train

    _one_thread()
    cls = ALGORITHMS[args.algo].Config
    cfg = config_from_args(cls, args)
    out = Path(args.out or f"runs/{args.algo}-seed{args.seed}")
    run = train(
        args.algo,
        cfg,
        out,
        seed=args.seed,
        tasks=resolve_tasks(args.tasks, args.seed),
        resume=args.resume,
        checkpoint_every=args.checkpoint_every,
        progress=args.progress,
    )
    print(f"checkpoint: {run.checkpoint}")
    print(f"curves: {out / 'charts.csv'}, {out / 'losses.csv'}, {out / 'process.csv'}")
    if args.export:
        from policy.train import export_policy

        if not run.finished:
            raise ConfigError(f"--export: the run in {str(out)!r} has not finished; train it to the end first")
        print(f"exported policy: {export_policy(run.checkpoint, args.export)}")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from policy.decision import load_decision_maker
    from policy.evaluate import evaluate, format_table, write_metrics

    _one_thread()
    dm = load_decision_maker(args.decision_maker)
    tasks = resolve_tasks(args.tasks, args.seed)
    rows = evaluate(
        dm, tasks, zones=args.zones, seed=args.seed, adapt_samples=args.adapt_samples, adapt_steps=args.adapt_steps
    )
    print(format_table(rows))
    out = Path(args.out or f"runs/evaluate-{getattr(dm, 'name', 'dm')}-seed{args.seed}")
    path = write_metrics(
        rows,
        out,
        {
            "decision_maker": args.decision_maker,
            "seed": args.seed,
            "tasks": args.tasks,
            "adapt_samples": args.adapt_samples,
        },
    )
    print(f"metrics: {path}, {out / 'metrics.csv'}")
    return 0


def register(subparsers) -> None:
    """Add the ``train`` and ``evaluate`` subcommands to the ``grindcell`` parser."""
    from policy.train import ALGORITHMS

    train_p = subparsers.add_parser("train", help="train a decision maker (PPO, PPO-BE, MAML-PPO-BE)")
    algos = train_p.add_subparsers(dest="algo", required=True, metavar="ALGO")
    for name, learner in ALGORITHMS.items():
        p = algos.add_parser(name, help=learner.help, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
        p.add_argument("--seed", type=int, default=0, help="seed of the whole run")
        p.add_argument("--tasks", default="train", help="'train', 'test' or a task TOML file")
        p.add_argument("--out", default=None, help="run folder (default runs/ALGO-seedN)")
        p.add_argument(
            "--resume",
            action=argparse.BooleanOptionalAction,
            default=True,
            help="continue from the run folder's checkpoint",
        )
        p.add_argument("--checkpoint-every", type=int, default=10, help="iterations between checkpoints")
        p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True, help="show a progress bar")
        p.add_argument("--export", default=None, help="also write the trained policy, without its experience, here")
        add_config_options(p, learner.Config)
        p.set_defaults(func=_train)
    ev = subparsers.add_parser("evaluate", help="adapt and evaluate a decision maker on tasks")
    ev.add_argument(
        "decision_maker", help="'model-based', 'maml-ppo-be' (the shipped checkpoint) or a checkpoint.pt of a learner"
    )
    ev.add_argument("--tasks", default="test", help="'train', 'test', a shipped task set (assets/tasks) or a TOML file")
    ev.add_argument("--zones", type=int, default=100, help="zones per task")
    ev.add_argument("--seed", type=int, default=0, help="seed of adaptation and evaluation envs")
    ev.add_argument("--adapt-samples", type=int, default=50, help="adaptation budget [transitions]")
    ev.add_argument("--adapt-steps", type=int, default=None, help="adaptation gradient steps")
    ev.add_argument("--out", default=None, help="folder for metrics.json and metrics.csv")
    ev.set_defaults(func=_evaluate)
