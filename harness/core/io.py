"""Atomic file writes: the one mechanism every table, marker, config and cache file uses.

A file is written to a temporary sibling and renamed over the target (``os.replace`` is
atomic on POSIX), so a reader sees the old file or the new one, never half of one, and a
process killed mid-write leaves at most a temporary file. The temporary file is removed
when the write fails (full disk, read-only folder, a value that does not serialise), and
the failure is raised as a :class:`~harness.core.errors.OutputError` naming the path.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from harness.core.errors import OutputError

CSV_FLOAT_FORMAT = "%.17g"  # round-trips every float64 exactly

# Open journals, {resolved folder: files written under it by this process}: a results
# folder records exactly the files its sweep wrote (harness.experiment.results), so a file
# a user put there, before or during the run, is never taken for the sweep's.
_JOURNALS: dict[Path, set[Path]] = {}
# {resolved folder: owns(relative path) -> bool}: a journaled write over an existing file
# the folder's owner does not own moves that file aside first (see _keep_aside).
_OWNS: dict[Path, Callable[[str], bool]] = {}


def check_output_file(path: str | Path, what: str = "--out") -> Path:
    """A path that a file can be written to: not a folder, parent creatable and writable."""
    p = Path(path).expanduser()
    if p.is_dir():
        raise OutputError(f"{what} {p}: is a folder; give a file name (e.g. {p / 'out.csv'})")
    parent = p.parent
    for anc in (parent, *parent.parents):
        if anc.exists():
            if not anc.is_dir():
                raise OutputError(f"{what} {p}: {anc} is a file, not a folder; choose another "
                                  "path")
            if not os.access(anc, os.W_OK | os.X_OK):
                raise OutputError(f"{what} {p}: folder {anc} is not writable; choose a "
                                  "writable folder")
            break
    return p


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``.

    On any exception the temporary file is removed and the exception propagates (an
    ``OSError`` as an :class:`OutputError` naming ``path``).
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
        os.close(fd)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        yield Path(tmp)
        # mkstemp makes the file owner-only (0600); give it the mode a plain open() would
        # (0666 less the umask), so results are as readable as any other file written here
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        _keep_aside(path)
        os.replace(tmp, path)
        note_written(path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def journal(folder: str | Path, owns: Callable[[str], bool] | None = None
            ) -> Iterator[set[Path]]:
    """Record every file this process writes under ``folder`` (through :func:`atomic_path`
    or :func:`note_written`) while the block runs; yields the set of resolved paths.

    ``owns(relative path)``: whether an existing file there is the folder owner's to
    replace; a write over one it does not own (nor wrote in this journal) moves the old
    file aside to ``<name>.orig`` first, with a warning. Re-entrant: an inner journal of
    the same folder shares the outer one.
    """
    key = Path(folder).expanduser().resolve()
    if key in _JOURNALS:
        yield _JOURNALS[key]
        return
    _JOURNALS[key] = written = set()
    if owns is not None:
        _OWNS[key] = owns
    try:
        yield written
    finally:
        del _JOURNALS[key]
        _OWNS.pop(key, None)


def _keep_aside(path: Path) -> None:
    """Move an existing file that a journaled folder's owner does not own out of the way
    of a write (to ``<name>.orig``, ``.orig.1``, ...)."""
    if not _OWNS or not path.exists():
        return
    import warnings

    from harness.core.errors import HarnessWarning
    p = path.resolve()
    for folder, owns in _OWNS.items():
        if folder in p.parents and p not in _JOURNALS[folder] \
                and not owns(str(p.relative_to(folder))):
            dest = keep_as_orig(path)
            warnings.warn(f"{path} was not written by this sweep: kept as {dest.name}",
                          HarnessWarning, stacklevel=4)
            return


def keep_as_orig(path: str | Path) -> Path:
    """Rename ``path`` to ``<name>.orig`` (``.orig.1``, ... when taken); the new path."""
    path = Path(path)
    dest, i = path.with_name(path.name + ".orig"), 0
    while dest.exists():
        i += 1
        dest = path.with_name(f"{path.name}.orig.{i}")
    os.replace(path, dest)
    return dest


def note_written(path: str | Path) -> None:
    """Count ``path`` as written by this process in every open journal of a folder above
    it (files another process wrote for us, e.g. a picture drawn in a worker)."""
    if not _JOURNALS:
        return
    p = Path(path).expanduser().resolve()
    for folder, written in _JOURNALS.items():
        if folder in p.parents:
            written.add(p)


def journaled(folder: str | Path) -> list[str] | None:
    """The files written under ``folder`` since its journal opened, relative, sorted; None
    when no journal of it is open."""
    key = Path(folder).expanduser().resolve()
    if key not in _JOURNALS:
        return None
    return sorted(str(p.relative_to(key)) for p in _JOURNALS[key])


def write_atomic(path: str | Path, data: str | bytes) -> None:
    """Write text (UTF-8) or bytes to ``path`` atomically."""
    with atomic_path(path) as tmp:
        if isinstance(data, bytes):
            tmp.write_bytes(data)
        else:
            tmp.write_text(data, encoding="utf-8")


def write_with(path: str | Path, writer: Callable[[Path], Any], suffix: str = ".tmp") -> None:
    """Atomically write ``path`` with ``writer(tmp_path)`` (e.g. ``np.savez``)."""
    with atomic_path(path, suffix=suffix) as tmp:
        writer(tmp)


def write_csv_atomic(df, path: str | Path) -> None:
    """A DataFrame as CSV (no index, floats at full precision), atomically."""
    with atomic_path(path) as tmp:
        df.to_csv(tmp, index=False, float_format=CSV_FLOAT_FORMAT)


def _json_default(o):
    import numpy as np
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def write_json_atomic(obj: Any, path: str | Path) -> None:
    """A JSON document (sorted keys, numpy values converted), atomically."""
    write_atomic(path, json.dumps(obj, indent=1, sort_keys=True, default=_json_default) + "\n")
