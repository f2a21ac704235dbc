"""A sweep's job and its result on disk: one folder per job, ``result.json`` written atomically when it ends.

A job is a module-level function ``fn(folder, **kwargs) -> metrics`` with its keyword
arguments and a key, the job's folder relative to the sweep's root (``t7-960000/sac/seed3``).
The function writes what it makes (checkpoints, recordings) into that folder; ``execute``
then writes ``result.json`` (the metrics, the job's spec, its wall time, where and in which
attempt it ran) through a temporary file renamed over it, so a job is finished exactly when
its ``result.json`` exists and holds the same spec. A spec is the function's name and its
keyword arguments as canonical JSON; its SHA-256 tells a result of other settings from one
of these (such a job is run again). ``execute`` is what a worker runs: it returns the
finished result at once if there is one (a retried task whose first attempt had finished),
and appends one line per attempt to ``attempts.jsonl``. The folder must be on a file system
that the driver and every worker see at the same path.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import json
import os
import socket
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

from models.errors import ConfigError
from models.outputs import atomic_write

RESULT_NAME = "result.json"
"""A finished job's result, in its folder."""
ATTEMPTS_NAME = "attempts.jsonl"
"""One line per attempt at a job (where and when it started)."""
PROGRESS_NAME = "progress.json"
"""A long job's progress so far, in its folder (``ProgressNote``): what the sweep's bar shows of it."""
PROGRESS_EVERY_S = 10.0
"""Least time between two progress writes of one job, and between two looks of the bar [s]."""
RESULT_FORMAT, RESULT_VERSION = "grindcell-job", 1


@dataclass(frozen=True)
class Job:
    """One unit of a sweep.

    Attributes:
        key: The job's folder relative to the sweep's root, ``/``-separated, unique in the sweep.
        fn: Module-level function ``fn(folder: Path, **kwargs) -> dict`` of JSON-ready metrics;
            an optional ``"line"`` entry is printed when the job ends.
        kwargs: Its keyword arguments (picklable; dataclasses, paths and tuples are fine).
        label: Name in the progress lines (the key if empty).
    """

    key: str
    fn: Callable[..., dict]
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    label: str = ""

    @property
    def name(self) -> str:
        """What the progress lines call it."""
        return self.label or self.key


def _canonical(value: Any) -> Any:
    """JSON-ready form of a keyword argument: dataclasses by class and fields, paths as text."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {f.name: _canonical(getattr(value, f.name)) for f in dataclasses.fields(value)}
        return {"__class__": type(value).__qualname__, **fields}
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_canonical(v) for v in value]
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, enum.Enum):
        return value.value
    if value is None or isinstance(value, bool | int | float | str):
        return value
    raise ConfigError(f"job argument {value!r} of type {type(value).__name__} has no canonical form for its spec")


def spec_of(job: Job) -> dict:
    """The job's spec: its function's module and name and its canonical keyword arguments."""
    return {"fn": f"{job.fn.__module__}:{job.fn.__qualname__}", "kwargs": _canonical(dict(job.kwargs))}


def spec_sha256(spec: dict) -> str:
    """SHA-256 of a spec's canonical JSON."""
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes: the input files a job reads (config, checkpoint, catalogue) go
    into its spec by content, so a changed file is a different job."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def check_key(key: str) -> str:
    """A job key must be a relative, normalised ``/`` path without ``..`` (ConfigError otherwise)."""
    parts = PurePosixPath(key).parts
    if not key or key.startswith("/") or any(p in ("", ".", "..") for p in parts) or "\\" in key or "\x00" in key:
        raise ConfigError(f"job key {key!r} must be a relative folder path without '.' or '..' parts")
    return key


def read_result(folder: Path, sha: str) -> dict | None:
    """The finished result in ``folder`` if it holds the spec ``sha``; None if absent, other or unreadable."""
    try:
        record = json.loads((folder / RESULT_NAME).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or record.get("format") != RESULT_FORMAT or record.get("spec_sha256") != sha:
        return None
    return record


class ProgressNote:
    """Writes a job's progress (``done`` of ``total`` ``unit``) into its folder, at most every ``PROGRESS_EVERY_S``.

    Training runs write one into their run folder, which in a sweep is their job's folder, so
    a sweep's bar can say how far its long jobs are (``running_line``). A stale note of an
    earlier part of a sweep says where the job will resume.
    """

    def __init__(self, folder: str | Path, total: int, unit: str = "transitions") -> None:
        self.path, self.total, self.unit, self.last = Path(folder) / PROGRESS_NAME, int(total), unit, -1e9

    def __call__(self, done: int, force: bool = False) -> None:
        """Note ``done``; written when forced or when the last write is old enough."""
        now = time.monotonic()
        if not force and now - self.last < PROGRESS_EVERY_S:
            return
        self.last = now
        text = json.dumps({"done": int(done), "total": self.total, "unit": self.unit, "time": time.time()})
        self.path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(self.path, lambda p: p.write_text(text))


def read_progress(folder: Path) -> dict | None:
    """The progress note in ``folder`` (``ProgressNote``), or None if absent or unreadable."""
    try:
        note = json.loads((Path(folder) / PROGRESS_NAME).read_text())
    except (OSError, ValueError):
        return None
    ok = isinstance(note, dict) and all(isinstance(note.get(k), int | float) for k in ("done", "total"))
    return note if ok else None


def running_line(root: Path, jobs, since: float) -> str:
    """The jobs of ``jobs`` that started after ``since`` (epoch seconds) and have no result, with their progress.

    Args:
        root: The sweep's root folder.
        jobs: The sweep's unfinished jobs.
        since: When this run of the sweep began (``time.time()``).

    Returns:
        e.g. ``"Table 7 SAC seed 0 41 %, Table 7 PPO seed 2"`` (a job without a note yet has no
        share); empty when none is running.
    """
    parts = []
    for job in jobs:
        folder = Path(root) / job.key
        tries = attempts(folder)
        if not tries or float(tries[-1].get("started", 0.0)) < since or (folder / RESULT_NAME).exists():
            continue
        note = read_progress(folder)
        share = f" {100 * note['done'] / note['total']:.0f} %" if note and note["total"] > 0 else ""
        parts.append(job.name + share)
    return ", ".join(parts)


def where() -> dict:
    """Host, process and Ray node (None outside Ray) of the caller."""
    node = None
    ray = sys.modules.get("ray")
    if ray is not None and ray.is_initialized():
        node = ray.get_runtime_context().get_node_id()
    return {"host": socket.gethostname(), "pid": os.getpid(), "node": node}


def attempts(folder: Path) -> list[dict]:
    """The attempts logged in a job's folder (each a started run of its function)."""
    try:
        lines = (folder / ATTEMPTS_NAME).read_text().splitlines()
    except OSError:
        return []
    out = []
    for line in lines:
        try:
            out.append(json.loads(line))
        except ValueError:  # a line cut by a kill mid-write
            continue
    return out


def _log_attempt(folder: Path, info: dict) -> int:
    line = json.dumps({**info, "started": time.time()}) + "\n"
    fd = os.open(folder / ATTEMPTS_NAME, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line.encode())  # one O_APPEND write: lines of concurrent attempts never interleave
    finally:
        os.close(fd)
    return len(attempts(folder))


def execute(job: Job, root: str) -> dict:
    """Run ``job`` under ``root`` unless it is finished; write its ``result.json``.

    Args:
        job: The job.
        root: The sweep's root folder (absolute).

    Returns:
        A brief of the result (key, wall time [s], attempt, where, whether it was finished
        already, its line), small enough for Ray's object store; the metrics stay in the file.
    """
    folder = Path(root) / check_key(job.key)
    folder.mkdir(parents=True, exist_ok=True)
    spec = spec_of(job)
    sha = spec_sha256(spec)
    done = read_result(folder, sha)
    if done is None:
        info = where()
        attempt = _log_attempt(folder, info)
        t0 = time.perf_counter()
        metrics = job.fn(folder, **job.kwargs)
        if not isinstance(metrics, dict):
            raise ConfigError(f"job {job.key}: {spec['fn']} returned {type(metrics).__name__}, not a dict of metrics")
        done = {
            "format": RESULT_FORMAT,
            "version": RESULT_VERSION,
            "key": job.key,
            "spec": spec,
            "spec_sha256": sha,
            "metrics": metrics,
            "wall_s": time.perf_counter() - t0,
            "attempt": attempt,
            **info,
            "finished": time.time(),
        }
        text = json.dumps(done, indent=1)  # fails on metrics that are not JSON before anything is written
        atomic_write(folder / RESULT_NAME, lambda p: p.write_text(text))
        reused = False
    else:
        reused = True
    line = done["metrics"].get("line", "")
    brief = {k: done.get(k) for k in ("key", "wall_s", "attempt", "host", "pid", "node")}
    return {**brief, "reused": reused, "line": line if isinstance(line, str) else ""}


__all__ = [
    "ATTEMPTS_NAME",
    "PROGRESS_NAME",
    "RESULT_NAME",
    "Job",
    "ProgressNote",
    "attempts",
    "check_key",
    "execute",
    "file_sha256",
    "read_progress",
    "read_result",
    "running_line",
    "spec_of",
    "spec_sha256",
    "where",
]
