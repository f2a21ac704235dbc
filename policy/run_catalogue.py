"""The user catalogue a run was made with: its record (path and content digest) and the refusal to go on with another.

A training checkpoint, a finished SB3 run and a report's runs folder each record the user
catalogue their figures were made with as ``{"file": path, "sha256": digest of its bytes}``,
or None for the shipped catalogue alone. Two records name the same catalogue when their
digests agree (the content counts, not the path: a file edited between runs is another
catalogue, a copy elsewhere is the same). Going on from such a run with another catalogue
would mix two sets of removal properties in one result, so it is refused with both records
and the two ways on: the catalogue the run was started with, or a new folder.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from models.catalogue import load_catalogue
from models.errors import CheckpointError, ConfigError
from policy.sweep.job import file_sha256

SHOWN_DIGEST = 16
"""Hex digits of a digest shown in messages (as ``checkpoint.code_version`` shows its source digest)."""
UNRECORDED = object()
"""A saved run that predates catalogue records (the key is absent, not None)."""


def catalogue_record(catalogue) -> dict[str, str] | None:
    """What a run records of its catalogue: the user file and the digest of its content as read.

    Args:
        catalogue: A models.catalogue.Catalogue, or None for the shipped one.

    Returns:
        ``{"file": path, "sha256": hex digest}``, or None when no user file extends the shipped catalogue.
    """
    user = getattr(catalogue, "user_file", "") or ""
    if not user:
        return None
    return {"file": user, "sha256": catalogue.user_sha256}


def file_record(path: str | Path | None) -> dict[str, str] | None:
    """The record of a user catalogue file by its absolute path and current content, None for none.

    What a sweep hands its jobs (workers on other machines read the file by this path); the
    file is checked by loading it (CatalogueError naming the file, table, key and value).
    """
    if path is None:
        return None
    return catalogue_record(load_catalogue(Path(path).resolve()))


def job_catalogue(path: str | None, sha256: str = ""):
    """The catalogue a sweep job was handed (``file_record``'s path and digest); None for the shipped one.

    Raises:
        ConfigError: the file's content is not the one the sweep started with.
    """
    if path is None:
        return None
    changed = ConfigError(f"catalogue file {path!r} changed while the sweep ran; run the sweep again")
    if file_sha256(path) != sha256:
        raise changed
    catalogue = load_catalogue(path)
    if catalogue.user_sha256 != sha256:  # edited between the two reads
        raise changed
    return catalogue


def describe(record: dict | None) -> str:
    """A record in words: ``'a.toml' (sha256 0123456789abcdef)``, or the shipped catalogue alone."""
    if record is None:
        return "none (the shipped catalogue alone)"
    return f"{record.get('file')!r} (sha256 {str(record.get('sha256'))[:SHOWN_DIGEST]})"


def same_catalogue(saved: Any, new: dict | None) -> bool:
    """Whether a saved record and a new one name the same catalogue (by content)."""
    if saved is None or new is None:
        return saved is None and new is None
    return isinstance(saved, dict) and saved.get("sha256") == new.get("sha256")


def check_same_catalogue(saved: Any, new: dict | None, where: str, fix: str) -> None:
    """Refuse to go on from a run made with another catalogue than ``new``.

    Args:
        saved: The run's record (``catalogue_record``), or ``UNRECORDED`` for a run that
            predates the records (accepted only without a user catalogue).
        new: The record of the catalogue asked for now.
        where: The file holding the saved record, as messages name it (``checkpoint 'run/checkpoint.pt'``).
        fix: The other way on, e.g. ``"a new run folder (--out)"``.

    Raises:
        CheckpointError: naming ``where``, both catalogues (path and digest) and what is allowed.
    """
    if saved is UNRECORDED:
        if new is None:
            return
        raise CheckpointError(
            f"{where} records no catalogue (written by an older grindcell); requested catalogue {describe(new)}; "
            f"allowed: no user catalogue, or {fix} for the new catalogue"
        )
    if same_catalogue(saved, new):
        return
    both = saved is not None and new is not None and saved.get("file") == new.get("file")
    if saved is None:
        same = "the shipped catalogue alone (no --catalogue and no `catalogue` in the task file)"
    else:
        same = f"the catalogue it was made with, {describe(saved)}"
    raise CheckpointError(
        f"{where}: catalogue = {describe(saved)}, the one it was made with; requested {describe(new)}"
        f"{', the same file edited since' if both else ''}; allowed: {same}, or {fix} for the new catalogue"
    )


__all__ = [
    "UNRECORDED",
    "catalogue_record",
    "check_same_catalogue",
    "describe",
    "file_record",
    "job_catalogue",
    "same_catalogue",
]
