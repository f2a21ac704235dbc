"""``grindcell train ALGO`` and ``grindcell evaluate``: options generated from the config dataclasses."""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import itertools
import typing
from pathlib import Path

from models import args as cli
from models.errors import ConfigError, UsageError
from models.outputs import prepare_out_dir
from models.schema import Count, Real
from policy.decision import check_decision, load_decision_maker
from policy.sweep.options import add_sweep_arguments
from policy.tasks import resolve_task_set, shipped_task_sets

CHECKPOINT_EVERY = cli.arg(Count[1, 1_000_000], "checkpoint_every")
"""``--checkpoint-every``: iterations between checkpoints, at least 1."""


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
    """One ``--field-name`` option per dataclass field, with its docstring, default and checked type.

    The option's type and range are the field's annotation (``n_envs: Count[1, 100_000]``):
    a value outside it is refused by the parser, naming the option, before any work.
    """
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls, include_extras=True)
    for f in dataclasses.fields(cls):
        flag = "--" + f.name.replace("_", "-")
        default = f.default
        help_text = docs.get(f.name, "")
        if isinstance(default, bool):
            parser.add_argument(
                flag, dest=f.name, action=argparse.BooleanOptionalAction, default=default, help=help_text
            )
        else:
            ann = hints[f.name]
            kind = cli.arg(ann, f.name)
            parser.add_argument(flag, dest=f.name, type=kind, choices=cli.choices(ann), default=default, help=help_text)


def config_from_args(cls: type, args: argparse.Namespace):
    """The dataclass built from the parsed options."""
    return cls(**{f.name: getattr(args, f.name) for f in dataclasses.fields(cls)})


TASKS_HELP = "'train', 'test', 'envelope', a shipped task set (assets/tasks: generalisation, ...) or a task TOML file"


def tasks_spec(text: str) -> str:
    """``--tasks``: ``train``, ``test``, a shipped task set by name or an existing .toml task file (argparse type)."""
    if text in ("train", "test", "envelope") or text in shipped_task_sets():
        return text
    if Path(text).suffix != ".toml":
        names = ", ".join(repr(n) for n in ("train", "test", "envelope", *shipped_task_sets()))
        raise argparse.ArgumentTypeError(f"{text!r} is not a task set; allowed: {names} or a .toml task file")
    return cli.existing_file("a task TOML file")(text)


def decision_spec(text: str) -> str:
    """A decision maker: model-based, a shipped name or a checkpoint file, either with +shield (argparse type)."""
    try:
        return check_decision(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


tasks_spec.annotation = decision_spec.annotation = Path  # checked argparse types (tests read it)
CATALOGUE_HELP = (
    "user catalogue TOML of [coating.NAME] and [sandpaper.GRIT] tables that adds to or overrides "
    "the shipped one (in place of a task or episode file's own `catalogue`)"
)


def add_catalogue_argument(parser: argparse.ArgumentParser, help_text: str = CATALOGUE_HELP) -> None:
    """Add ``--catalogue FILE`` (train, evaluate, calibrate, episode, report)."""
    parser.add_argument("--catalogue", type=cli.catalogue_file, default=None, metavar="FILE", help=help_text)


def user_catalogue(args: argparse.Namespace):
    """The catalogue ``--catalogue`` names (checked, before any work), or None without one."""
    from models.catalogue import load_catalogue

    return load_catalogue(args.catalogue) if args.catalogue is not None else None


def _one_thread() -> None:
    """Small networks on a shared 2-core machine: one torch thread is faster and fair."""
    import torch

    torch.set_num_threads(1)


def _train(args: argparse.Namespace) -> int:
    from policy.train import ALGORITHMS, train

    _one_thread()
    cls = ALGORITHMS[args.algo].Config
    cfg = config_from_args(cls, args)
    if args.seeds is not None:
        if args.export is not None:
            raise UsageError("--export cannot be combined with --seeds: export one seed's run with --seed N")
        return _train_seeds(args, cfg)
    task_set = resolve_task_set(args.tasks, args.seed, user_catalogue(args))
    out = prepare_out_dir(args.out or f"runs/{args.algo}-seed{args.seed}", "run folder")
    export = export_target(args.export) if args.export is not None else None
    run = train(
        args.algo,
        cfg,
        out,
        seed=args.seed,
        tasks=task_set.tasks,
        resume=args.resume,
        checkpoint_every=args.checkpoint_every,
        progress=args.progress,
        catalogue=task_set.catalogue,
    )
    print(f"checkpoint: {run.checkpoint}")
    print(f"curves: {out / 'charts.csv'}, {out / 'losses.csv'}, {out / 'process.csv'}")
    if export is not None:
        from policy.train import export_policy

        if not run.finished:
            raise ConfigError(f"--export: the run in {str(out)!r} has not finished; train it to the end first")
        print(f"exported policy: {export_policy(run.checkpoint, export)}")
    return 0


def export_target(text: str) -> Path:
    """The ``--export`` file, its folder created and test-written before any training (ConfigError if unusable)."""
    path = Path(text)
    if path.is_dir():
        raise ConfigError(f"--export {text!r} is a folder; give the file to write the policy to")
    prepare_out_dir(path.parent, "--export folder")
    return path


def _train_seeds(args: argparse.Namespace, cfg) -> int:
    from policy.sweep import sweep_options
    from policy.train_sweep import seed_folders, train_seeds

    if not args.resume:
        raise UsageError(
            "--no-resume cannot be combined with --seeds: a sweep goes on from its finished runs; give a new --out"
        )
    root, keys = seed_folders(args.algo, args.seeds, args.out)
    for key in keys.values():  # every run folder usable before any training
        prepare_out_dir(root / key, "run folder")
    resolve_task_set(args.tasks, args.seeds[0], user_catalogue(args))  # a bad file fails here, not in a worker
    sweep = sweep_options(args)
    checkpoints = train_seeds(
        args.algo,
        cfg,
        args.seeds,
        args.tasks,
        args.out,
        args.checkpoint_every,
        sweep,
        progress=args.progress,
        catalogue=args.catalogue,
    )
    for path in checkpoints:
        print(f"checkpoint: {path}")
    if len(checkpoints) < len(args.seeds):
        print(f"{len(checkpoints)} of {len(args.seeds)} seeds trained; the same command trains the rest")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from policy.evaluate import evaluate, format_table, write_metrics

    _one_thread()
    dm = load_decision_maker(args.decision_maker)
    tasks, catalogue = resolve_task_set(args.tasks, args.seed, user_catalogue(args))
    out = prepare_out_dir(args.out or f"runs/evaluate-{getattr(dm, 'name', 'dm')}-seed{args.seed}", "output folder")
    rows = evaluate(
        dm,
        tasks,
        zones=args.zones,
        seed=args.seed,
        adapt_samples=args.adapt_samples,
        adapt_steps=args.adapt_steps,
        catalogue=catalogue,
        stop_guard_mm=args.stop_guard_mm,
    )
    print(format_table(rows))
    path = write_metrics(
        rows,
        out,
        {
            "decision_maker": args.decision_maker,
            "seed": args.seed,
            "tasks": args.tasks,
            "catalogue": catalogue.user_file or None,
            "adapt_samples": args.adapt_samples,
            "stop_guard_mm": args.stop_guard_mm,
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
        seeds = p.add_mutually_exclusive_group()
        seeds.add_argument("--seed", type=cli.seed, default=0, help="seed of the whole run")
        seeds.add_argument(
            "--seeds",
            type=cli.seed_range,
            default=None,
            help="A-B: one run per seed, fanned out (runs/ALGO-seedN each, or OUT/seedN with --out)",
        )
        p.add_argument("--tasks", type=tasks_spec, default="train", help=TASKS_HELP)
        add_catalogue_argument(p)
        p.add_argument("--out", type=cli.text, default=None, help="run folder (default runs/ALGO-seedN)")
        p.add_argument(
            "--resume",
            action=argparse.BooleanOptionalAction,
            default=True,
            help="continue from the run folder's checkpoint",
        )
        p.add_argument(
            "--checkpoint-every", type=CHECKPOINT_EVERY, default=10, help="iterations between checkpoints (>= 1)"
        )
        p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True, help="show a progress bar")
        p.add_argument(
            "--export",
            type=cli.text,
            default=None,
            help="also write the trained policy, without its experience, to this file (not with --seeds)",
        )
        add_sweep_arguments(p)
        add_config_options(p, learner.Config)
        p.set_defaults(func=_train)
    ev = subparsers.add_parser("evaluate", help="adapt and evaluate a decision maker on tasks")
    ev.add_argument(
        "decision_maker",
        type=decision_spec,
        help="'model-based', 'maml-ppo-be' (the shipped checkpoint) or a checkpoint.pt of a learner; "
        "a learner's with '+shield' runs behind the model-based shield (policy/shield.py)",
    )
    ev.add_argument("--tasks", type=tasks_spec, default="test", help=TASKS_HELP)
    add_catalogue_argument(ev)
    ev.add_argument("--zones", type=cli.arg(Count[1, 1_000_000], "zones"), default=100, help="zones per task")
    ev.add_argument("--seed", type=cli.seed, default=0, help="seed of adaptation and evaluation envs")
    ev.add_argument(
        "--adapt-samples",
        type=cli.arg(Count[0, 50], "adapt_samples"),
        default=50,
        help="adaptation budget [transitions], 0-50 (few-shot)",
    )
    ev.add_argument(
        "--adapt-steps", type=cli.arg(Count[0, 1000], "adapt_steps"), default=None, help="adaptation gradient steps"
    )
    ev.add_argument(
        "--stop-guard-mm",
        type=cli.arg(Real[0.0, 0.02], "stop_guard_mm"),
        default=None,
        help="guard of the stop rule in the zone MDP (models/stop_rule.py) [mm]: 0.01 is the cell's; "
        "default: the MDP's, 0, the rule the learners were trained on",
    )
    ev.add_argument("--out", type=cli.text, default=None, help="folder for metrics.json and metrics.csv")
    ev.set_defaults(func=_evaluate)
