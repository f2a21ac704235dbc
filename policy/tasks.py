"""Grinding tasks of the zone MDP: the paper's 24 training tasks, 5 test tasks, and user files.

A task is what a process engineer sets up for one coated region: coating, target residual
thickness, sandpaper grit, the paper's usage time when the task starts, and the range of
initial zone thickness. Its hidden part, ``k_factor`` (true removal coefficient over the
catalogue nominal, default range 0.7-1.3, DESIGN.md), is known to the simulator only; no
observation or decision maker ever reads it.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from models.catalogue import Catalogue, default_catalogue
from models.errors import ConfigError, check_range
from models.process import TARGET_RANGE_MM, THICKNESS_RANGE_MM

TASK_DIR = Path(__file__).resolve().parent.parent / "assets" / "tasks"
"""Shipped task files; ``grindcell evaluate --tasks NAME`` reads ``TASK_DIR / NAME.toml``."""
K_FACTOR_RANGE = (0.7, 1.3)
"""Default range of the hidden removal-coefficient factor (DESIGN.md realism floor)."""
WEAR_FACTOR_RANGE = (0.8, 1.25)
"""Default range of the hidden factor on the paper's wear and loading rates."""


@dataclass(frozen=True)
class Task:
    """One grinding task.

    Attributes:
        name: Identifier used in reports.
        coating: Coating catalogue name.
        target_mm: Target residual thickness H [mm].
        grit: FEPA P grit of the sandpaper.
        usage_s: Sandpaper usage time at the task's start [s].
        thickness_mm: (low, high) range of a zone's initial mean thickness [mm].
        k_factor: Hidden ratio of the true to the nominal removal coefficient [-].
        wear_factor: Hidden multiplier on the paper's wear and loading rates [-].
    """

    name: str
    coating: str
    target_mm: float
    grit: int
    usage_s: float
    thickness_mm: tuple[float, float]
    k_factor: float = 1.0
    wear_factor: float = 1.0

    def validate(self, catalogue: Catalogue | None = None) -> Task:
        """Check every field; return self. Raises ConfigError naming the field."""
        cat = catalogue or default_catalogue()
        cat.coating(self.coating)
        cat.sandpaper(self.grit)
        f = f"task.{self.name}"
        check_range(f"{f}.target_mm", self.target_mm, *TARGET_RANGE_MM, "mm")
        check_range(f"{f}.usage_s", self.usage_s, 0.0, 600.0, "s")
        lo, hi = self.thickness_mm
        check_range(f"{f}.thickness_mm[0]", lo, *THICKNESS_RANGE_MM, "mm")
        check_range(f"{f}.thickness_mm[1]", hi, lo, THICKNESS_RANGE_MM[1], "mm")
        if lo <= self.target_mm + 0.05:
            raise ConfigError(
                f"{f}.thickness_mm[0] = {lo!r} mm leaves no allowance above target_mm = "
                f"{self.target_mm!r} mm; it must exceed target + 0.05 mm"
            )
        check_range(f"{f}.k_factor", self.k_factor, 0.2, 5.0)
        check_range(f"{f}.wear_factor", self.wear_factor, 0.2, 5.0)
        return self


TRAIN_TARGETS_MM = {"TR-52": (1.0, 1.4), "TR-48": (0.35, 0.8), "TR-42A": (0.35, 0.6), "TR-42D": (0.9, 1.3)}
"""Two targets per coating for the training set (paper section 3.2)."""
TRAIN_GRITS = (240, 400, 600)
"""Three sandpapers of different grinding capability for the training set."""


def _hidden(rng: np.random.Generator, k_range: tuple[float, float]) -> tuple[float, float]:
    return float(rng.uniform(*k_range)), float(rng.uniform(*WEAR_FACTOR_RANGE))


def training_tasks(seed: int = 0, k_range: tuple[float, float] = K_FACTOR_RANGE) -> list[Task]:
    """The 24 training tasks: 4 coatings x 2 targets x 3 grits, hidden factors from ``seed``.

    Args:
        seed: Seed of the hidden factors and usage times.
        k_range: Range of the hidden removal-coefficient factor.

    Returns:
        The tasks, in a fixed order.
    """
    rng = np.random.default_rng([seed, 24])
    tasks = []
    for coating, targets in TRAIN_TARGETS_MM.items():
        for target in targets:
            for grit in TRAIN_GRITS:
                lo = max(0.6, target + 0.4)
                hi = min(4.0, target + 2.0)
                usage = float(np.round(rng.uniform(3.0, 90.0), 1))
                tasks.append(
                    Task(
                        f"{coating}/H{target:g}/P{grit}", coating, target, grit, usage, (lo, hi), *_hidden(rng, k_range)
                    )
                )
    return tasks


def test_tasks(seed: int = 0, k_range: tuple[float, float] = K_FACTOR_RANGE) -> list[Task]:
    """The 5 test tasks, after the paper's Table 8 (grits or targets unseen in training).

    Args:
        seed: Seed of the hidden factors.
        k_range: Range of the hidden removal-coefficient factor.

    Returns:
        The tasks, in a fixed order.
    """
    rng = np.random.default_rng([seed, 5])
    spec = [
        ("TR-52", 1.2, 320, 60.0, (1.77, 3.16)),
        ("TR-42A", 0.5, 800, 10.0, (0.77, 1.31)),
        ("TR-42D", 1.1, 600, 30.0, (1.59, 2.16)),
        ("TR-48", 1.5, 240, 45.0, (2.12, 3.37)),
        ("TR-52", 1.0, 180, 85.0, (1.77, 3.16)),
    ]
    return [
        Task(f"test{i + 1}:{c}/H{h:g}/P{g}", c, h, g, u, th, *_hidden(rng, k_range))
        for i, (c, h, g, u, th) in enumerate(spec)
    ]


def load_tasks(path: str | Path, catalogue: Catalogue | None = None) -> list[Task]:
    """Read user tasks from a TOML file of ``[[task]]`` tables and validate them.

    Each table has ``name``, ``coating``, ``target_mm``, ``grit``, ``usage_s``,
    ``thickness_mm = [low, high]`` and optionally ``k_factor`` and ``wear_factor`` (the
    simulator's hidden truth; 1.0 when omitted).

    Args:
        path: TOML file.
        catalogue: Catalogue to check coatings and grits against; the shipped one if None.

    Returns:
        The tasks in file order.
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"task file {str(p)!r} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"task file {str(p)!r} is not valid TOML: {exc}") from None
    rows = data.get("task")
    if not isinstance(rows, list) or not rows:
        raise ConfigError(f"task file {str(p)!r} needs at least one [[task]] table")
    allowed = {"name", "coating", "target_mm", "grit", "usage_s", "thickness_mm", "k_factor", "wear_factor"}
    tasks = []
    for i, row in enumerate(rows):
        extra = sorted(set(row) - allowed)
        if extra:
            raise ConfigError(f"task[{i}]: unknown field {extra[0]!r}; known: {', '.join(sorted(allowed))}")
        missing = sorted(allowed - {"k_factor", "wear_factor"} - set(row))
        if missing:
            raise ConfigError(f"task[{i}]: missing field {missing[0]!r}")
        th = row["thickness_mm"]
        if not (isinstance(th, list) and len(th) == 2):
            raise ConfigError(f"task[{i}].thickness_mm = {th!r} must be [low, high] in mm")
        task = Task(
            str(row["name"]),
            str(row["coating"]),
            row["target_mm"],
            row["grit"],
            row["usage_s"],
            (th[0], th[1]),
            row.get("k_factor", 1.0),
            row.get("wear_factor", 1.0),
        )
        tasks.append(task.validate(catalogue))
    return tasks


test_tasks.__test__ = False  # a task set, not a pytest test, when imported into test modules
