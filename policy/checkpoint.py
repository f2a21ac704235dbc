"""Training checkpoints: atomic writes, run identity (config, seed, catalogue, code version) and RNG states.

A checkpoint is one ``torch.save`` file written to a temporary name in the target folder,
flushed, fsync'ed and renamed over the old one (``os.replace`` is atomic on POSIX), so a kill at
any moment leaves either the previous or the new checkpoint, never a torn one. It carries
everything the next iteration depends on: learner networks, optimisers and RNGs, the picklable
workspace (envs with their RNGs and open episodes, pools), the global torch / numpy / python
RNG states and the logged curves, so a resumed run reproduces an uninterrupted one exactly.
Checkpoints are pickles: load only files you trust.
"""

from __future__ import annotations

import hashlib
import os
import random
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import torch

from models.errors import CheckpointError
from models.outputs import temp_path
from policy.run_catalogue import UNRECORDED, check_same_catalogue

FORMAT = 1
"""Checkpoint format version; a file of another version is refused."""
_PACKAGES = ("policy", "models")


def code_version() -> dict[str, str]:
    """Package version and a SHA-256 over the source of the packages a run depends on."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for pkg in _PACKAGES:
        for f in sorted((root / pkg).glob("*.py")):
            h.update(f.name.encode())
            h.update(f.read_bytes())
    try:
        version = metadata.version("grindcell")
    except metadata.PackageNotFoundError:
        version = "0.1.0+src"
    return {"package": version, "source_sha256": h.hexdigest()[:16]}


def capture_rng() -> dict[str, Any]:
    """Global RNG states of torch, numpy and python."""
    legacy = np.random.get_state()  # noqa: NPY002 - the legacy global state is what must be saved
    return {"torch": torch.get_rng_state(), "numpy": legacy, "python": random.getstate()}


def restore_rng(state: dict[str, Any]) -> None:
    """Restore ``capture_rng()`` output."""
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])  # noqa: NPY002 - restores the legacy global state
    random.setstate(state["python"])


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` atomically (temp file in the same folder, fsync, rename).

    Args:
        path: Destination file.
        payload: Picklable dict; ``format`` and ``code_version`` are added.

    Returns:
        The destination path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path(path)  # named so that the next run into the folder removes it if this one is killed
    data = {"format": FORMAT, "code_version": code_version(), **payload}
    try:
        with open(tmp, "wb") as fh:
            torch.save(data, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    try:
        fd = os.open(path.parent, os.O_RDONLY)
    except OSError:
        return path
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    return path


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read a checkpoint written by ``save_checkpoint``.

    Args:
        path: Checkpoint file.

    Returns:
        The payload dict.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r} does not exist")
    try:
        data = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # a torn or foreign file: say so in our terms
        raise CheckpointError(f"checkpoint {str(path)!r} is unreadable: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        got = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise CheckpointError(f"checkpoint {str(path)!r} has format {got!r}; expected {FORMAT}")
    return data


def check_same_run(
    saved: dict[str, Any],
    algo: str,
    seed: int,
    config: dict[str, Any],
    catalogue: dict[str, str] | None = None,
    path: str | Path = "",
    defaults: dict[str, Any] | None = None,
) -> None:
    """Refuse to resume a checkpoint of another algorithm, seed, configuration or catalogue.

    A setting the checkpoint does not hold (one added to the config after it was written) is
    the same when the run asks for its default, which is what the checkpoint's run had.

    Args:
        saved: The loaded checkpoint.
        algo: Learner name of the run asked for.
        seed: Its seed.
        config: Its config dataclass as a dict.
        catalogue: Its catalogue's record (policy.run_catalogue.catalogue_record; None: the shipped one).
        path: The checkpoint file (for messages).
        defaults: The config class's defaults by field name; None: every field must be saved.
    """
    if saved.get("algo") != algo:
        raise CheckpointError(f"checkpoint is of algorithm {saved.get('algo')!r}; requested {algo!r}")
    if saved.get("seed") != seed:
        raise CheckpointError(f"checkpoint has seed {saved.get('seed')!r}; requested {seed!r}")
    old = saved.get("config", {})
    for key in sorted(set(old) | set(config)):
        if key not in old and defaults is not None and key in defaults and config.get(key) == defaults[key]:
            continue
        if old.get(key) != config.get(key):
            raise CheckpointError(
                f"checkpoint config {key} = {old.get(key)!r} differs from requested {config.get(key)!r}"
            )
    check_same_catalogue(
        saved.get("catalogue", UNRECORDED),
        catalogue,
        f"checkpoint {str(path)!r}",
        "a new run folder (--out)",
    )
