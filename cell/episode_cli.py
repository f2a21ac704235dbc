"""``grindcell episode``: run a full-cell episode headlessly and print the files it wrote."""

from __future__ import annotations

import argparse
import time

from cell.episode_config import load_episode_config


def _episode(args: argparse.Namespace) -> int:
    from cell.episode import Episode

    overrides = {}
    if args.seed is not None:
        overrides["seed"] = args.seed
    if args.decision is not None:
        overrides["decision"] = args.decision
    if args.out is not None:
        overrides["out_dir"] = args.out
    cfg = load_episode_config(args.config, **overrides)
    t0 = time.perf_counter()
    live = None
    if args.view:
        from cell.viewer import LiveViewer

        episode = Episode(cfg, progress=not args.quiet)
        live = LiveViewer(episode.scene, episode.plan.target_mm, episode.field.zone, host=args.host, port=args.port)
        print(f"live viewer at {live.url}")
        episode.live = live
    else:
        episode = Episode(cfg, progress=not args.quiet)
    print(
        f"planned {len(episode.plan.zones)} zones in {len(cfg.regions)} regions "
        f"({time.perf_counter() - t0:.1f} s); grinding with {cfg.decision}"
    )
    try:
        result = episode.run()
    finally:
        if live is not None:
            live.close()
    print(result.summary.read_text())
    print(f"wall time {time.perf_counter() - t0:.1f} s")
    print(f"recording: {result.recording}")
    print(f"summary:   {result.summary}")
    for p in result.plots:
        print(f"plot:      {p}")
    return 0


def register(sub) -> None:
    """Add the ``episode`` subcommand."""
    p = sub.add_parser("episode", help="run a full-cell episode headlessly (default: the shipped cabin)")
    p.add_argument("config", nargs="?", default=None, help="episode TOML (default: assets/episodes/default.toml)")
    p.add_argument("--seed", type=int, default=None, help="override the config's seed")
    p.add_argument(
        "--decision", default=None, help="'model-based', 'maml-ppo-be' (shipped) or a checkpoint from `grindcell train`"
    )
    p.add_argument("--out", default=None, help="output folder (default: the config's out_dir)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--view", action="store_true", help="show the running episode in a browser (viser)")
    p.add_argument("--host", default="127.0.0.1", help="viewer interface (default loopback only)")
    p.add_argument("--port", type=int, default=8080, help="viewer port")
    p.set_defaults(func=_episode)
