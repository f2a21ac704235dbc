"""Grinding tasks of the zone MDP: the paper's 24 training tasks, 5 test tasks, and user files.

A task is what a process engineer sets up for one coated region: coating, target residual
thickness, sandpaper grit, the paper's usage time when the task starts, and the range of
initial zone thickness. Its hidden part, ``k_factor`` (true removal coefficient over the
catalogue nominal, default range 0.7-1.3, DESIGN.md), is known to the simulator only; no
observation or decision maker ever reads it.

A task file may name a user catalogue, ``catalogue = "my-coatings.toml"`` above its tables (a
relative path is read relative to the task file): its tasks may then use that file's coatings
and grits (models.catalogue.Catalogue.extended). ``load_task_set`` and ``resolve_task_set``
return the tasks with the catalogue they are checked against, for the envs that run them.
"""

from pathlib import Path
from typing import NamedTuple

import numpy as np
from pydantic import model_validator

from models.calibration import max_pass_depth_mm
from models.catalogue import Catalogue, default_catalogue, load_catalogue
from models.errors import CatalogueError, ConfigError
from models.process import BAND_MM, GRIT_RANGE, TARGET_RANGE_MM, THICKNESS_RANGE_MM
from models.realism import K_FACTOR_RANGE, WEAR_FACTOR_RANGE
from models.schema import Count, Invalid, Name, Range, Real, check_tables, read_toml, schema, validate

TASK_DIR = Path(__file__).resolve().parent.parent / "assets" / "tasks"
"""Shipped task files; ``grindcell evaluate --tasks NAME`` reads ``TASK_DIR / NAME.toml``."""


@schema("task")
class Task:
    """One grinding task; built checked (types, ranges, allowance), ``validate`` adds the catalogue."""

    name: Name
    """Identifier used in reports."""
    coating: Name
    """Coating catalogue name."""
    target_mm: Real[TARGET_RANGE_MM[0], TARGET_RANGE_MM[1]]
    """Target residual thickness H [mm]."""
    grit: Count[GRIT_RANGE[0], GRIT_RANGE[1]]
    """FEPA P grit of the sandpaper (a catalogue grit)."""
    usage_s: Real[0.0, 600.0]
    """Sandpaper usage time at the task's start [s]."""
    thickness_mm: Range[THICKNESS_RANGE_MM[0], THICKNESS_RANGE_MM[1]]
    """(low, high) range of a zone's initial mean thickness [mm]; low at least the band above the target."""
    k_factor: Real[0.2, 5.0] = 1.0
    """Hidden ratio of the true to the nominal removal coefficient [-]."""
    wear_factor: Real[0.2, 5.0] = 1.0
    """Hidden multiplier on the paper's wear and loading rates [-]."""

    @model_validator(mode="after")
    def _allowance(self):
        lo, target = self.thickness_mm[0], self.target_mm
        if lo < target + BAND_MM:
            where = "above" if target >= lo else f"less than the band ({BAND_MM:g} mm) below"
            raise Invalid(
                ("target_mm",),
                target,
                f"the target is {where} the initial thickness, thickness_mm[0] = {lo!r} mm",
                f"target_mm <= thickness_mm[0] - {BAND_MM:g} mm",
            )
        return self

    def validate(self, catalogue: Catalogue | None = None) -> "Task":
        """Check the coating and grit against a catalogue (the shipped one if None); return self."""
        cat = catalogue or default_catalogue()
        for key in ("coating", "grit"):
            try:
                cat.coating(self.coating) if key == "coating" else cat.sandpaper(self.grit)
            except CatalogueError as exc:
                raise CatalogueError(f"task.{self.name}.{key} = {getattr(self, key)!r}: {exc}") from None
        return self


@schema("", {"task": "task"})
class TaskFile:
    """A task file: one ``[[task]]`` table per task."""

    task: tuple[Task, ...]
    """The tasks (at least one)."""
    catalogue: Name | None = None
    """User catalogue file whose coatings and grits the tasks may use beside the shipped ones."""

    @model_validator(mode="after")
    def _some(self):
        if not self.task:
            raise Invalid(("task",), [], "no task", "at least one [[task]] table")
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


ENVELOPE_K_RANGE = (0.5, 1.8)
"""Hidden removal factors of the envelope task set: wider than the realism floor's range, so that
a policy trained on it has met removal rates beyond any one catalogue entry's error [-]."""
ENVELOPE_WEAR_RANGE = (0.6, 1.6)
"""Hidden wear factors of the envelope task set [-]."""
ENVELOPE_USAGE_S = (0.0, 600.0)
"""Usage time of the paper at an envelope task's start, fresh to well worn [s]."""
ENVELOPE_TARGET_MM = (0.35, 2.0)
"""Targets of the envelope task set: the paper's minimum to a thick residual coat [mm]."""
ENVELOPE_ALLOWANCE_MM = (0.25, 3.5)
"""Range from which an envelope task's lowest and highest initial allowance are drawn [mm]."""
ENVELOPE_HARD_PASSES = 8
"""An envelope task's largest allowance is at most this many of its hardest nominal passes
(models.calibration.max_pass_depth_mm times its hidden factor), so that every task can be
finished within a zone's pass limit as the paper dulls, as a process engineer would set it."""


def envelope_tasks(seed: int = 0, n: int = 48, catalogue: Catalogue | None = None) -> list[Task]:
    """``n`` tasks drawn over the whole operating envelope of a catalogue (domain randomisation).

    The paper's 24 training tasks use three grits, fresh papers and hidden factors within the
    catalogue's error; a cell meets every grit and coating of its catalogue, papers worn for
    minutes, thick allowances and lots that remove far faster or slower than listed. The tasks
    take the catalogue's coatings in turn; each draws its grit uniformly from the catalogue, its
    target, usage time and allowance range from the ``ENVELOPE_*`` ranges (the allowance capped
    by ``ENVELOPE_HARD_PASSES``) and its hidden factors from ``ENVELOPE_K_RANGE`` and
    ``ENVELOPE_WEAR_RANGE``. ``grindcell train --tasks envelope`` trains on them; the shipped
    MAML-PPO-BE checkpoint is trained so (assets/policies/README.md).

    Args:
        seed: Seed of the draws.
        n: Number of tasks.
        catalogue: Catalogue whose coatings and grits are drawn; the shipped one if None.

    Returns:
        The tasks, in draw order.
    """
    cat = catalogue or default_catalogue()
    coatings, grits = sorted(cat.coatings), sorted(cat.sandpapers)
    rng = np.random.default_rng([seed, 48])
    tasks = []
    for i in range(n):
        coating = coatings[i % len(coatings)]
        grit = int(grits[int(rng.integers(len(grits)))])
        target = float(np.round(rng.uniform(*ENVELOPE_TARGET_MM), 2))
        usage = float(np.round(rng.uniform(*ENVELOPE_USAGE_S), 1))
        k, wear = float(rng.uniform(*ENVELOPE_K_RANGE)), float(rng.uniform(*ENVELOPE_WEAR_RANGE))
        cap = ENVELOPE_HARD_PASSES * k * max_pass_depth_mm(cat, coating, grit, usage)
        a, b = np.sort(rng.uniform(ENVELOPE_ALLOWANCE_MM[0], max(min(ENVELOPE_ALLOWANCE_MM[1], cap), 0.6), size=2))
        lo = float(np.round(target + max(a, BAND_MM + 0.05), 2))
        hi = float(np.round(max(target + b, lo + 0.3), 2))
        name = f"env{i + 1}:{coating}/H{target:g}/P{grit}"
        tasks.append(Task(name, coating, target, grit, usage, (lo, hi), k, wear))
    return tasks


class TaskSet(NamedTuple):
    """Tasks and the catalogue they were checked against (the one their envs must read)."""

    tasks: list[Task]
    """The tasks, in order."""
    catalogue: Catalogue
    """The shipped catalogue, extended by a user catalogue file where one was named."""


def load_task_set(path: str | Path, catalogue: Catalogue | None = None) -> TaskSet:
    """Read user tasks from a TOML file of ``[[task]]`` tables and validate them.

    Each table has ``name``, ``coating``, ``target_mm``, ``grit``, ``usage_s``,
    ``thickness_mm = [low, high]`` and optionally ``k_factor`` and ``wear_factor`` (the
    simulator's hidden truth; 1.0 when omitted). A top-level ``catalogue = "FILE"`` names a
    user catalogue file, read relative to the task file.

    Args:
        path: TOML file.
        catalogue: Catalogue to check coatings and grits against, in place of the file's
            ``catalogue`` (``--catalogue``); the file's, or the shipped one, if None.

    Returns:
        The tasks in file order and their catalogue.

    Raises:
        ConfigError: naming the file, the task, the key, the value and what is allowed.
    """
    p = Path(path)
    source = f"task file {str(p)!r}"
    data = read_toml(p, "task")
    named = {k: data.pop(k) for k in ("catalogue",) if k in data}  # a top-level key above the tables
    check_tables(data, {"task": "[[task]]"}, source)
    parsed = validate(TaskFile, {"task": data.get("task", []), **named}, source)
    if catalogue is None and parsed.catalogue is not None:
        try:
            catalogue = load_catalogue(p.parent / parsed.catalogue)
        except CatalogueError as exc:
            raise CatalogueError(f"{source}: catalogue = {parsed.catalogue!r}: {exc}") from None
    cat = catalogue or default_catalogue()
    tasks = list(parsed.task)
    for i, task in enumerate(tasks):
        try:
            task.validate(cat)
        except CatalogueError as exc:
            raise CatalogueError(
                f"{source}: task[{i}] ({task.name}){str(exc).removeprefix(f'task.{task.name}')}"
            ) from None
    return TaskSet(tasks, cat)


def load_tasks(path: str | Path, catalogue: Catalogue | None = None) -> list[Task]:
    """The tasks of a task file (``load_task_set`` without the catalogue)."""
    return load_task_set(path, catalogue).tasks


test_tasks.__test__ = False  # a task set, not a pytest test, when imported into test modules


def shipped_task_sets() -> tuple[str, ...]:
    """Names of the task files shipped in ``assets/tasks`` (``--tasks generalisation``)."""
    return tuple(sorted(p.stem for p in TASK_DIR.glob("*.toml")))


def resolve_task_set(spec: str, seed: int, catalogue: Catalogue | None = None) -> TaskSet:
    """The tasks of ``spec`` and their catalogue.

    Args:
        spec: ``train`` (24 tasks), ``test`` (5 tasks), ``envelope`` (48 tasks over the catalogue's
            envelope, ``envelope_tasks``), a shipped task file by name, or a TOML task file.
        seed: Seed of the paper's task sets' hidden factors.
        catalogue: Catalogue in place of a task file's own (``--catalogue``); the task file's,
            or the shipped one, if None.

    Returns:
        The tasks, checked against the catalogue, and the catalogue.
    """
    if spec in ("train", "test", "envelope"):
        cat = catalogue or default_catalogue()
        if spec == "envelope":
            return TaskSet([t.validate(cat) for t in envelope_tasks(seed, catalogue=cat)], cat)
        tasks = training_tasks(seed) if spec == "train" else test_tasks(seed)
        return TaskSet([t.validate(cat) for t in tasks], cat)
    if Path(spec).suffix == ".toml":
        return load_task_set(spec, catalogue)
    shipped = shipped_task_sets()
    if spec in shipped:
        return load_task_set(TASK_DIR / f"{spec}.toml", catalogue)
    allowed = f"'train', 'test', 'envelope', one of {', '.join(shipped)} or a .toml task file"
    raise ConfigError(f"tasks {spec!r} must be {allowed}")


def resolve_tasks(spec: str, seed: int, catalogue: Catalogue | None = None) -> list[Task]:
    """The tasks of ``spec`` (``resolve_task_set`` without the catalogue)."""
    return resolve_task_set(spec, seed, catalogue).tasks
