"""Output places checked before work starts (the CLI's ``--out``/``--report``, and library calls
that write files): one check, so that no command fails with a traceback after an hour's work."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from deconav.errors import DecoNavError


def check_output(path: str | Path, directory: bool) -> None:
    """Refuse an output place that cannot be written, before any work: a file named where a
    directory is wanted or the other way round, a parent that is a file, or a place not
    writable. Missing parent directories are fine (they are created).

    Writability is probed by creating a temporary file, which is exact where permission bits
    are not (root, read-only mounts, ACLs).
    """
    path = Path(path)
    if not str(path).strip():
        raise DecoNavError("output path is empty")
    if path.exists():
        if directory and not path.is_dir():
            raise DecoNavError(f"{path}: exists and is not a directory")
        if not directory and path.is_dir():
            raise DecoNavError(f"{path}: is a directory, expected a file name")
    place = path if directory and path.is_dir() else path.parent
    while not place.exists():
        if place == place.parent:
            break
        place = place.parent
    if not place.is_dir():
        raise DecoNavError(f"{path}: {place} is not a directory")
    try:
        with tempfile.TemporaryFile(dir=place):
            pass
    except OSError as exc:
        raise DecoNavError(f"{path}: cannot write in {place} ({exc.strerror or exc})") from None
    if not directory and path.exists() and not os.access(path, os.W_OK):
        raise DecoNavError(f"{path}: the file exists and cannot be overwritten")
