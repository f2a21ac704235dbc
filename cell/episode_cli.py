"""``grindcell episode``: run a full-cell episode headlessly and print the files it wrote.

Everything is checked before planning: the arguments, the config file, the seed's output
folder (created and test-written), the decision maker's checkpoint and, with ``--view``, the
viewer's address. ``--seeds A-B`` runs one episode per seed as a sweep (cell.episode_sweep).
"""

from __future__ import annotations

import argparse
import time

from cell.episode_config import load_episode_config
from cell.listen import check_bind
from models import args as cli
from models.errors import UsageError
from models.outputs import prepare_out_dir
from policy.cli import add_catalogue_argument, decision_spec
from policy.decision import load_decision_maker
from policy.sweep.options import add_sweep_arguments


def _episode_seeds(args: argparse.Namespace) -> int:
    from cell.episode_sweep import episode_seeds
    from policy.sweep import sweep_options

    if args.view:
        raise UsageError("--view shows one episode; it cannot be combined with --seeds")
    made = episode_seeds(
        args.config, args.seeds, args.decision, args.out, sweep_options(args), not args.quiet, catalogue=args.catalogue
    )
    if made is None:
        print("episodes: seeds are left; the same command runs them")
        return 0
    md, js, text = made
    print(text)
    print(f"seeds table: {md}, {js}")
    return 0


def _episode(args: argparse.Namespace) -> int:
    if args.seeds is not None:
        return _episode_seeds(args)
    given = {"seed": args.seed, "decision": args.decision, "out_dir": args.out, "catalogue": args.catalogue}
    overrides = {k: v for k, v in given.items() if v is not None}
    cfg = load_episode_config(args.config, **overrides)
    out = prepare_out_dir(cfg.seed_dir, "output folder")
    if args.view:
        check_bind(args.host, args.port)
    if cfg.decision != "model-based":  # a checkpoint that does not load fails here, not after planning
        load_decision_maker(cfg.decision)
    from cell.episode import Episode

    t0 = time.perf_counter()
    print(f"episode seed {cfg.seed}: outputs in {out}/", flush=True)
    episode = Episode(cfg, progress=not args.quiet)
    live = None
    try:
        if args.view:
            from cell.viewer import LiveViewer

            live = LiveViewer(episode.scene, episode.plan.target_mm, episode.field.zone, host=args.host, port=args.port)
            print(f"live viewer at {live.url}")
            episode.live = live
        print(
            f"planned {len(episode.plan.zones)} zones in {len(cfg.regions)} regions "
            f"({time.perf_counter() - t0:.1f} s); grinding with {cfg.decision}",
            flush=True,
        )
        result = episode.run()
    finally:
        if live is not None:
            live.close()
    print(result.summary.read_text())
    print(f"wall time {time.perf_counter() - t0:.1f} s")
    print(f"recording: {result.recording}")
    print(f"summary:   {result.summary}")
    print(f"summary:   {result.summary_json}")
    for p in result.plots:
        print(f"plot:      {p}")
    return 0


def register(sub) -> None:
    """Add the ``episode`` subcommand."""
    p = sub.add_parser("episode", help="run a full-cell episode headlessly (default: the shipped cabin)")
    p.add_argument(
        "config",
        nargs="?",
        default=None,
        type=cli.existing_file("an episode TOML file"),
        help="episode TOML (default: assets/episodes/default.toml)",
    )
    seeds = p.add_mutually_exclusive_group()
    seeds.add_argument("--seed", type=cli.seed, default=None, help="override the config's seed")
    seeds.add_argument(
        "--seeds",
        type=cli.seed_range,
        default=None,
        help="A-B: one episode per seed (OUT/seedN each), fanned out, and a table over the seeds",
    )
    p.add_argument(
        "--decision",
        type=decision_spec,
        default=None,
        help="'model-based', 'maml-ppo-be' (shipped) or a checkpoint from `grindcell train`; either learned one "
        "with '+shield' behind the model-based shield (policy/shield.py)",
    )
    p.add_argument(
        "--out", type=cli.text, default=None, help="output folder (default: the config's out_dir); seed N in OUT/seedN/"
    )
    add_catalogue_argument(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--view", action="store_true", help="show the running episode in a browser (viser)")
    p.add_argument("--host", type=cli.text, default="127.0.0.1", help="viewer interface (default loopback only)")
    p.add_argument("--port", type=cli.port, default=8080, help="viewer port")
    add_sweep_arguments(p)
    p.set_defaults(func=_episode)
