"""The dry-run CLI's arguments: each a checked type (models.args), and the rules between them.

Every value is checked by the parser, with the argument's name, the value and what is
allowed, before anything else runs; ``check_args`` then refuses combinations that make no
sense, also before any work.
"""

import argparse

from cell.dry_run.emulators.twin import twin_spec
from cell.episode_config import DEFAULT_EPISODE
from models import args as cli
from models.errors import UsageError
from models.process import FEED_RANGE_MM_S, FORCE_RANGE_N, SPINDLE_RANGE_RPM
from models.schema import Count, Real

EPISODE_ONLY = ("--zones", "--standoff-mm", "--feed-mm-s")
"""Arguments that apply to ``--episode`` only."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Declare the ``dry-run`` arguments on its parser, each with its checked type."""
    p.add_argument(
        "--episode",
        nargs="?",
        const=str(DEFAULT_EPISODE),
        default=None,
        type=cli.existing_file("an episode TOML file"),
        metavar="CONFIG",
        help="dry-run the planned episode (episode TOML; the shipped default without a value)",
    )
    zones = cli.arg(Count[1, 10_000], "zones")
    p.add_argument("--zones", type=zones, default=None, help="with --episode: zones to dry-run, from the first (1)")
    standoff = cli.arg(Real[0.0, 200.0], "standoff_mm")
    p.add_argument("--standoff-mm", type=standoff, default=None, help="with --episode: tool standoff [mm] (20)")
    p.add_argument(
        "--duration-s",
        type=cli.arg(Real[0.01, 86_400.0], "duration_s"),
        default=None,
        help="raster duration [s] (default 10); with --episode: cut the trajectory to this long",
    )
    p.add_argument("--rate-hz", type=cli.arg(Real[1.0, 5000.0], "rate_hz"), default=500.0, help="control rate [Hz]")
    priority = cli.arg(Count[0, 99], "rt_priority")
    p.add_argument(
        "--rt-priority",
        type=priority,
        default=0,
        help="run the loop under SCHED_FIFO at this priority (1-99); 0: normal",
    )
    p.add_argument(
        "--emulator-rt-priority",
        type=priority,
        default=0,
        help="run the emulators under SCHED_FIFO at this priority (1-99; they stand for devices on their own CPUs)",
    )
    p.add_argument("--out", type=cli.text, default=None, help="output folder (runs/dry-run-<time>)")
    p.add_argument(
        "--trajectory",
        type=cli.existing_file("a trajectory .npz"),
        default=None,
        help=".npz with q (N, 6) [rad] and dt_s; default: synthetic raster",
    )
    p.add_argument(
        "--force-n",
        type=cli.arg(Real[FORCE_RANGE_N[0], FORCE_RANGE_N[1]], "force_n"),
        default=None,
        help="force set-point [N] (raster: 40; episode: the decision maker's)",
    )
    p.add_argument(
        "--spindle-rpm",
        type=cli.arg(Real[SPINDLE_RANGE_RPM[0], SPINDLE_RANGE_RPM[1]], "spindle_rpm"),
        default=None,
        help="spindle speed [rpm] (raster: 400; episode: the decision's)",
    )
    feed = cli.arg(Real[FEED_RANGE_MM_S[0], FEED_RANGE_MM_S[1]], "feed_mm_s")
    p.add_argument("--feed-mm-s", type=feed, default=None, help="with --episode: feed [mm/s] (the decision's)")
    limits, registers = cli.existing_file("a limits TOML file"), cli.existing_file("a register TOML file")
    p.add_argument("--limits", type=limits, default=None, help="hardware limits TOML (assets/hil/limits.toml)")
    p.add_argument("--registers", type=registers, default=None, help="register file TOML (assets/hil/registers.toml)")
    p.add_argument("--arm", type=cli.endpoint, default=None, help="arm GJS1 HOST:PORT")
    p.add_argument("--spindle", type=cli.endpoint, default=None, help="spindle Modbus HOST:PORT")
    p.add_argument("--actuator", type=cli.endpoint, default=None, help="actuator Modbus HOST:PORT")
    p.add_argument(
        "--twin",
        type=twin_spec,
        default="first-order",
        help="arm emulator twin: 'first-order', 'mujoco' (the plant) or 'module:factory'",
    )
    p.add_argument("--modbus-transport", choices=("inline", "thread"), default="inline")
    p.add_argument(
        "--kinematics",
        choices=("stand-in", "controller"),
        default="controller",
        help="robot model of the supervisor and the retract: the controller's Pinocchio model or the DH stand-in",
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")


def check_args(ns: argparse.Namespace) -> argparse.Namespace:
    """Refuse argument combinations that make no sense (each value was checked by the parser).

    A saved trajectory and ``--episode`` exclude each other, device addresses come all three
    or none, and the episode-only arguments need ``--episode``.

    Returns:
        ``ns``.
    """
    if ns.trajectory is not None and ns.episode is not None:
        raise UsageError("argument --trajectory: not allowed with argument --episode")
    given = [e for e in (ns.arm, ns.spindle, ns.actuator) if e is not None]
    if given and len(given) != 3:
        raise UsageError("arguments --arm, --spindle, --actuator: give all three, or none (emulators on 127.0.0.1)")
    if ns.episode is None:
        for flag in EPISODE_ONLY:
            if getattr(ns, flag[2:].replace("-", "_")) is not None:
                raise UsageError(f"argument {flag}: applies with --episode only")
    return ns
