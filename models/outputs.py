"""Output folders: checked and test-written before the work, stale temporary files removed, atomic writes.

Every file a run writes goes first to a temporary file in the same folder, named
``.<name>.<pid>.<token>.tmp<suffix>``, and is renamed over its final name when complete; a
killed run leaves only such temporary files, which the next run into that folder removes
(those of a process that is still running are left alone).
"""

from __future__ import annotations

import os
import re
import secrets
from collections.abc import Callable
from pathlib import Path

from models.errors import ConfigError

TEMP_PATTERN = re.compile(r"^\.(?P<name>.+?)\.(?P<pid>\d+)(?:\.[0-9a-f]{8})?\.tmp(?:\.\w+)?$")
"""Temporary files of an atomic write (``temp_path``); they carry the writer's pid (the dry run's
of earlier versions, ``.dry_run.h5.<pid>.tmp``, carry no token). The name is matched lazily: a
token of eight decimal digits would otherwise be read as the pid, with the real pid taken into
the name, and a live writer's file removed as stale."""
LEGACY_TEMP = re.compile(r"^\.episode-seed\d+\.h5\.[a-z0-9_]{8}\.tmp$")
"""Recording temporary files of grindcell before the pid was in the name (always stale)."""


def temp_path(path: str | Path) -> Path:
    """A fresh temporary file name beside ``path`` (same suffix, so writers infer the format)."""
    p = Path(path)
    return p.with_name(f".{p.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp{p.suffix}")


def atomic_write(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Write ``path`` through a temporary file renamed over it when ``write(tmp)`` is done.

    Args:
        path: Final file.
        write: Writes the file it is given.

    Returns:
        ``path``.
    """
    p = Path(path)
    tmp = temp_path(p)
    try:
        write(tmp)
        os.replace(tmp, p)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return p


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def remove_stale_temps(folder: str | Path) -> list[Path]:
    """Remove the temporary files that killed runs left in ``folder``.

    Returns:
        The files removed.
    """
    removed = []
    for f in Path(folder).glob(".*.tmp*"):
        m = TEMP_PATTERN.match(f.name)
        ours = m is not None and not _alive(int(m["pid"]))
        if not (ours or LEGACY_TEMP.match(f.name)) or not f.is_file():
            continue
        try:
            f.unlink()
            removed.append(f)
        except OSError:
            pass
    return removed


def prepare_out_dir(folder: str | Path, what: str = "output folder") -> Path:
    """Create ``folder``, prove it writable with a test file, and remove stale temporary files.

    Called before any planning or training, so that an unusable folder costs no work.

    Args:
        folder: The folder.
        what: What it is, for messages (``"--out"``).

    Returns:
        The folder as a Path.

    Raises:
        ConfigError: naming the folder and why it cannot be used.
    """
    if not isinstance(folder, str | os.PathLike) or not str(folder) or "\x00" in str(folder):
        raise ConfigError(f"{what} = {folder!r} is not a folder path")
    p = Path(folder)
    name = f"{what} {str(p)!r}"
    for part in (p, *p.parents):
        if part.exists() and not part.is_dir():
            where = "" if part == p else f" cannot be used: {str(part)!r}"
            raise ConfigError(f"{name}{where} is a file, not a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"{name} cannot be created: {exc.strerror or exc}") from None
    probe = temp_path(p / "write-test")
    try:
        with open(probe, "wb") as fh:
            fh.write(b"grindcell write test\n")
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as exc:
        raise ConfigError(f"{name} is not writable: {exc.strerror or exc}") from None
    finally:
        probe.unlink(missing_ok=True)
    remove_stale_temps(p)
    return p


__all__ = ["atomic_write", "prepare_out_dir", "remove_stale_temps", "temp_path"]
