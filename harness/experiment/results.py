"""A sweep's results folder: who owns it, what may be removed, and what its files must be.

Results take hours to make and one command to lose, so a sweep never removes what it did
not write, never replaces another sweep's results unasked, and never trusts a task's
marker without checking its files. The rules here:

* **Ownership.** A results folder belongs to one sweep, recorded in ``sweep.json`` (the
  resolved config's identity, and the list of files it wrote: exactly those its process
  wrote while it held the folder, harness.core.io.journal, never "every file there").
  A sweep writes only into an empty or new folder, or into its own folder with
  ``--resume`` (same resolved config), or into a previous sweep's folder with
  ``--overwrite``, which removes that sweep's files (and says which). Files that no sweep
  wrote are never removed: their presence is an error naming the folder and the files.
* **Nothing is deleted before validation.** :func:`plan_folder` only inspects and returns
  what would be removed; the caller removes (:func:`remove_planned`) once the config has
  been validated and the executor has started.
* **One sweep at a time.** :func:`folder_lock` holds ``sweep.lock`` (the owner's pid,
  host and start time) for the sweep's life; a second run, ``--resume`` or
  ``--overwrite`` of a folder whose owner is alive is refused (:class:`FolderBusyError`),
  a lock left by a dead process is taken over with a warning. The lock file is never
  listed, recorded or removed as a result file.
* **Edits kept.** A report.md the user edited (its digest is not the recorded one) is
  moved to ``report.md.orig`` before the folder is claimed again or a new report is
  written (:func:`keep_edited`).
* **Verified files.** A task's marker carries each file's row count and SHA-256
  (:func:`file_digest`); :func:`verify_files` re-checks them before a task is trusted on
  ``--resume`` or merged. :func:`seal_folder` records the merged tables' digests, so the
  report can tell an edited or truncated table from the one the merge wrote.
"""

from __future__ import annotations

import contextlib
import fnmatch
import hashlib
import json
import os
import re
import shutil
import socket
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from harness.core.errors import HarnessWarning, OutputError
from harness.core.io import journal, journaled, keep_as_orig, write_json_atomic

RECORD = "sweep.json"
RECORD_FORMAT = 1
LOCK = "sweep.lock"
TASKS_DIR = "tasks"
# Top-level files a sweep (run + merge + report) writes under these names. Anything else
# (plots, pictures, common/) is the sweep's only when its record lists it: the record
# lists exactly what the sweep's process wrote (harness.core.io.journal), so a user's
# notes or photos are never taken for results, whatever their name or extension.
SWEEP_FILES = ("config.toml", "provenance.json", "grasps.csv", "trials.csv", "summary.csv",
               "timings.csv", "task_errors.csv", "report.md", "report.json", RECORD)
# Task files: <task_id>.grasps.csv / .trials.csv / .json, and the tasks' lock files.
TASK_PATTERNS = ("*.grasps.csv", "*.trials.csv", "*.json", "*.lock")
# The atomic writer's temporary file: "." + target name + mkstemp's 8 characters + suffix
# (harness.core.io.atomic_path); a run killed mid-write leaves one.
_TEMP = re.compile(r"^\.(?P<target>.+)\.[a-z0-9_]{8}\.tmp(\.png)?$")
# The common-grasp search's folder (harness.experiment.common_grasp_section.COMMON_DIR).
COMMON_DIR = "common"
MAX_LISTED = 5  # files named in a message; the count says how many more


class OutputFolderError(OutputError):
    """A results folder the sweep may not write into (foreign files, another config)."""


class FolderBusyError(OutputFolderError):
    """A results folder another live sweep is writing into (its ``sweep.lock``)."""


@dataclass(frozen=True)
class FolderPlan:
    """What a sweep will do with its results folder (nothing done yet)."""

    out_dir: Path
    mode: str                       # "new" | "resume" | "overwrite"
    remove: tuple[Path, ...] = ()   # files to remove once validation and start-up succeeded
    notes: tuple[str, ...] = field(default=())

    def describe_removal(self) -> str:
        if not self.remove:
            return ""
        names = [str(p.relative_to(self.out_dir)) for p in self.remove[:MAX_LISTED]]
        more = len(self.remove) - len(names)
        return (f"--overwrite: removing {len(self.remove)} file(s) of the previous sweep in "
                f"{self.out_dir}: {', '.join(names)}{f' and {more} more' if more else ''}")


# ---------------------------------------------------------------------------------------
# file digests
# ---------------------------------------------------------------------------------------
def file_digest(path: str | Path) -> dict:
    """``{"rows", "bytes", "sha256"}`` of a CSV: data rows = lines after the header."""
    data = Path(path).read_bytes()
    lines = data.count(b"\n") + (1 if data and not data.endswith(b"\n") else 0)
    return {"rows": max(lines - 1, 0), "bytes": len(data),
            "sha256": hashlib.sha256(data).hexdigest()}


def verify_files(files: dict[str, str | Path], digests: object) -> str:
    """"" when every file exists with its recorded digest, else why not (one phrase)."""
    if not isinstance(digests, dict):
        return "the marker has no file digests (written by an older version)"
    for key, path in files.items():
        want = digests.get(key)
        p = Path(path)
        if not isinstance(want, dict) or "sha256" not in want:
            return f"the marker has no digest for {p.name}"
        if not p.is_file():
            return f"{p.name} is missing"
        got = file_digest(p)
        if got["sha256"] != want["sha256"]:
            return (f"{p.name} changed ({got['rows']} rows, {got['bytes']} bytes; the marker "
                    f"says {want.get('rows')} rows, {want.get('bytes')} bytes)")
    return ""


# ---------------------------------------------------------------------------------------
# ownership
# ---------------------------------------------------------------------------------------
# The merged tables whose digests sweep.json records (harness.experiment.merge writes them),
# and the report's files (a user's edit of report.md is kept aside, not overwritten).
SEALED_TABLES = ("grasps.csv", "trials.csv", "summary.csv", "timings.csv", "task_errors.csv")
REPORTS = ("report.md",)


def read_record(out_dir: Path) -> dict | None:
    """The folder's sweep record, or None when there is none or it is unreadable."""
    p = Path(out_dir) / RECORD
    try:
        rec = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) and rec.get("format") == RECORD_FORMAT else None


def write_record(out_dir: Path, identity: str, state: str, files: list[str] | None = None,
                 extra: dict | None = None) -> None:
    """Record that ``out_dir`` belongs to the sweep of config ``identity``."""
    rec = {"format": RECORD_FORMAT, "config": identity, "state": state,
           "files": sorted(files or [])}
    rec.update(extra or {})
    write_json_atomic(rec, Path(out_dir) / RECORD)


def seal_folder(out_dir: Path, identity: str) -> None:
    """Record the sweep as done: the files it wrote (the record's, and those this process
    wrote since the folder was locked) and the digests of its merged tables and report
    (call again after the report)."""
    out_dir = Path(out_dir)
    tables = {t: file_digest(out_dir / t) for t in SEALED_TABLES if (out_dir / t).is_file()}
    write_record(out_dir, identity, "done", own_files(out_dir),
                 extra={"tables": tables | _report_digests(out_dir)})


def _report_digests(out_dir: Path) -> dict[str, dict]:
    """The report files' digests: of the ones this process wrote, else as recorded (a
    report.md the user edited keeps the digest of the one the sweep wrote, so the next
    report can tell)."""
    old = (read_record(out_dir) or {}).get("tables") or {}
    mine = set(journaled(out_dir) or ())
    return {t: file_digest(out_dir / t) if t in mine else old[t] for t in REPORTS
            if (out_dir / t).is_file() and (t in mine or t in old)}


def own_files(out_dir: Path) -> list[str]:
    """The files of ``out_dir`` that its sweep wrote, task files aside: those its record
    lists and those this process wrote since it locked the folder (without a lock, the
    sweep's fixed names) that still exist."""
    out_dir = Path(out_dir)
    record = read_record(out_dir) or {}
    written = journaled(out_dir)
    if written is None:
        written = [f for f in SWEEP_FILES if (out_dir / f).is_file()]
    return sorted(f for f in {*record.get("files", ()), *written}
                  if f != LOCK and not f.startswith(TASKS_DIR + "/")
                  and (out_dir / f).is_file())


def record_report(out_dir: Path) -> None:
    """A report written into a finished sweep's folder (``harness report``): its files and
    digests join the record, the state stays as it was."""
    out_dir = Path(out_dir)
    record = read_record(out_dir)
    if record is None:
        return
    extra = {k: v for k, v in record.items() if k not in ("format", "config", "state",
                                                          "files")}
    extra["tables"] = dict(record.get("tables") or {}) | _report_digests(out_dir)
    write_record(out_dir, str(record.get("config")), str(record.get("state")),
                 own_files(out_dir), extra=extra)


def keep_edited(out_dir: Path) -> list[Path]:
    """Before the report is written again or the folder overwritten: every report file the
    user edited (its digest is not the one the record holds) is moved to ``<name>.orig``
    (``.orig.1``, ... if taken), with a warning; returns the new paths."""
    out_dir = Path(out_dir)
    recorded = (read_record(out_dir) or {}).get("tables") or {}
    kept = []
    for name in REPORTS:
        p, want = out_dir / name, recorded.get(name)
        if p.is_file() and isinstance(want, dict) and \
                file_digest(p)["sha256"] != want.get("sha256"):
            kept.append(keep_as_orig(p))
            warnings.warn(f"{p} was edited after the sweep wrote it: kept as "
                          f"{kept[-1].name}", HarnessWarning, stacklevel=3)
    return kept


def folder_files(out_dir: Path) -> list[str]:
    """Every file under ``out_dir``, relative, sorted (folders themselves are not listed)."""
    out_dir = Path(out_dir)
    return sorted(str(p.relative_to(out_dir)) for p in out_dir.rglob("*")
                  if (p.is_file() or p.is_symlink()) and p != out_dir / LOCK)


def _is_sweep_file(rel: str, record: dict | None) -> bool:
    parts = Path(rel).parts
    listed = set(record.get("files", ())) if record is not None else set()
    if rel in listed:
        return True
    temp = _TEMP.match(parts[-1])
    if len(parts) == 1:
        return rel in SWEEP_FILES or (record is not None and temp is not None)
    if len(parts) == 2 and parts[0] == TASKS_DIR:
        return temp is not None or any(fnmatch.fnmatch(parts[1], pat)
                                       for pat in TASK_PATTERNS)
    if len(parts) == 2 and parts[0] == COMMON_DIR and record is not None:
        return temp is not None
    return False


def _listing(out_dir: Path, rels: list[str]) -> str:
    shown = ", ".join(rels[:MAX_LISTED])
    more = len(rels) - MAX_LISTED
    return shown + (f" and {more} more" if more > 0 else "")


# Folders of the repository (beside the package) that results may never be written into.
SOURCE_DIRS = ("harness", "tests", "models", "docs", "experiments", "benchmarks")
# The system's own folders: results written there (as root) would mix with the OS's files,
# and /proc, /sys, /dev are not files at all.
SYSTEM_DIRS = ("/bin", "/boot", "/dev", "/etc", "/lib", "/lib32", "/lib64", "/libx32",
               "/proc", "/run", "/sbin", "/sys", "/usr", "/var/lib", "/var/run")


def check_output_location(out_dir: str | Path) -> None:
    """Refuse a results folder that is empty text, the file system's root, a system folder
    or under one, or inside the harness's own source (the installed package, or the source
    folders of the repository that holds it)."""
    import harness
    if not str(out_dir).strip():
        raise OutputFolderError("--output '': empty; give a folder for the results (e.g. "
                                "results/<name>)")
    given = Path(out_dir).expanduser()
    target = Path(os.path.abspath(given))  # not resolve(): /proc/self/cwd would leak
    if target == Path(target.anchor):
        raise OutputFolderError(f"--output {out_dir}: the file system's root; give a folder "
                                "of its own for the results (e.g. results/<name>)")
    real = Path(os.path.realpath(target))
    for sysdir in map(Path, SYSTEM_DIRS):
        if any(t == sysdir or sysdir in t.parents for t in (target, real)):
            raise OutputFolderError(f"--output {out_dir}: inside the system folder {sysdir}; "
                                    "results go elsewhere (e.g. results/<name>)")
    pkg = Path(harness.__file__).resolve().parent
    repo = pkg.parent
    places = [pkg]
    if (repo / "pyproject.toml").is_file():  # a source checkout (editable install)
        places += [repo / d for d in SOURCE_DIRS]
    for place in places:
        if real == place or place in real.parents:
            raise OutputFolderError(
                f"--output {out_dir}: inside the harness's source folder {place}; results "
                "go elsewhere (e.g. results/<name> or a folder outside the repository)")


def check_folder_path(out_dir: Path) -> None:
    """Refuse an ``--output`` that is a file or lies under one (inspects only)."""
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputFolderError(f"--output {out_dir} is a file; give a folder for the results")
    for anc in out_dir.parents:
        if anc.exists():
            if not anc.is_dir():
                raise OutputFolderError(f"--output {out_dir}: {anc} is a file, not a folder")
            break


def plan_folder(out_dir: str | Path, identity: str, resume: bool = False,
                overwrite: bool = False) -> FolderPlan:
    """Decide how a sweep of config ``identity`` may use ``out_dir``; raise if it may not.

    Inspects only: nothing is created or removed here.
    """
    out_dir = Path(out_dir).expanduser()
    if resume and overwrite:
        raise OutputFolderError("--resume and --overwrite exclude each other: resume keeps "
                                "finished tasks, overwrite removes them")
    check_folder_path(out_dir)
    files = folder_files(out_dir) if out_dir.is_dir() else []
    if not out_dir.exists() or (not files and _created_by_lock(out_dir)):
        if resume:
            raise OutputFolderError(f"--resume: {out_dir} does not exist; there is nothing to "
                                    "resume (run without --resume)")
        return FolderPlan(out_dir, "new")
    if not files:
        if resume:
            raise OutputFolderError(f"--resume: {out_dir} is empty; there is nothing to resume "
                                    "(run without --resume)")
        return FolderPlan(out_dir, "new")
    record = read_record(out_dir)
    # Without a record only the known names count as a sweep's (an older harness version),
    # and a folder holding anything else is not a results folder at all: refused. With one,
    # the files it does not list are the user's: kept, never removed (and never written
    # over: harness.core.io moves a file in the way aside, see folder_lock).
    foreign = {f: None for f in files if not _is_sweep_file(f, record)}
    if foreign and record is None:
        raise OutputFolderError(
            f"results folder {out_dir} holds {len(foreign)} file(s) no sweep wrote "
            f"({_listing(out_dir, list(foreign))}) and no sweep record; the harness never removes "
            "them: move them or choose another --output")
    kept = (f"keeping {len(foreign)} file(s) no sweep wrote: "
            f"{_listing(out_dir, list(foreign))}",) if foreign else ()
    same = record is not None and record.get("config") == identity
    if resume:
        if not same:
            what = ("no sweep record" if record is None
                    else f"the results of another config ({record.get('config')})")
            raise OutputFolderError(
                f"--resume: {out_dir} holds {what}, not of this config ({identity}); resume "
                "with the config.toml stored there, use --overwrite to replace them, or "
                "choose another --output")
        # Temporary files of a run killed mid-write are ours and incomplete: removed.
        stale = tuple(out_dir / f for f in files
                      if f not in foreign and _TEMP.match(Path(f).name))
        return FolderPlan(out_dir, "resume", stale, kept)
    if not overwrite:
        whose = "this config's" if same else "another sweep's"
        raise OutputFolderError(
            f"results folder {out_dir} already holds {whose} results ({len(files)} files); "
            "use --resume to finish or verify them, --overwrite to replace them, or choose "
            "another --output")
    remove = tuple(out_dir / f for f in files if f not in foreign)
    return FolderPlan(out_dir, "overwrite", remove, kept)


def remove_planned(plan: FolderPlan) -> None:
    """Remove the previous sweep's files (``--overwrite``; a resume's stale temp files),
    after validation and start-up; a report the user edited is kept aside first."""
    keep_edited(plan.out_dir)
    for p in plan.remove:
        try:
            p.unlink()
        except FileNotFoundError:
            pass
    tdir = plan.out_dir / TASKS_DIR
    if plan.remove and tdir.is_dir() and not any(tdir.iterdir()):
        shutil.rmtree(tdir, ignore_errors=True)


# ---------------------------------------------------------------------------------------
# the folder lock
# ---------------------------------------------------------------------------------------
# folders this process holds, {resolved path: [depth, created]}: folder_lock is re-entrant,
# so the CLI can hold it across run_sweep and the report while run_sweep takes it too;
# ``created``: the folder did not exist before the lock (plan_folder treats it as absent
# while it holds nothing else).
_HELD: dict[Path, list] = {}


def _created_by_lock(out_dir: Path) -> bool:
    held = _HELD.get(Path(out_dir).resolve())
    return bool(held and held[1])


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    except OSError:
        return False
    return True


def _pid_start(pid: int) -> str | None:
    """The process's start time in clock ticks since boot (/proc), to tell a reused pid."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        return stat.rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None


def lock_owner(out_dir: str | Path) -> dict | None:
    """The live owner of ``out_dir``'s lock ({"pid", "host", "since"}), or None when the
    folder is unlocked or its lock is stale (dead pid on this host). Inspects only."""
    owner = _read_lock(Path(out_dir).expanduser() / LOCK)
    return owner if owner is not None and _lock_is_live(owner) else None


def _read_lock(path: Path) -> dict | None:
    try:
        owner = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        return {"pid": None, "host": None}  # unreadable: half-written or damaged
    return owner if isinstance(owner, dict) else {"pid": None, "host": None}


def _lock_is_live(owner: dict) -> bool:
    pid, host = owner.get("pid"), owner.get("host")
    if not isinstance(pid, int):
        return False  # damaged lock file: nobody can be holding it usefully
    if host != socket.gethostname():
        return True  # another machine's process: cannot be checked from here
    if not _pid_alive(pid):
        return False
    start = owner.get("start")
    return start is None or _pid_start(pid) in (None, start)  # a reused pid is not it


def busy_message(out_dir: Path, owner: dict) -> str:
    pid, host = owner.get("pid"), owner.get("host")
    here = host == socket.gethostname()
    who = f"pid {pid}" if here else f"pid {pid} on host {host}"
    stop = f" (kill {pid})" if here else ""
    dead = "" if here else f"; if it is no longer running, remove {out_dir / LOCK}"
    return (f"results folder {out_dir}: another sweep ({who}, since "
            f"{owner.get('since', '?')}) is running in it; wait for it to finish or stop "
            f"it{stop}, then run again (--resume keeps its finished tasks), or choose "
            f"another --output{dead}")


@contextlib.contextmanager
def folder_lock(out_dir: str | Path) -> Iterator[Path]:
    """Hold ``<out_dir>/sweep.lock`` while the block runs: one sweep per results folder.

    Raises :class:`FolderBusyError` when a live process (this host: its pid exists and
    started when the lock says; another host: always assumed live) holds it. A stale lock
    (dead pid) is taken over with a warning. Re-entrant within a process: the CLI holds it
    across ``run_sweep`` and the report, and ``run_sweep`` takes it again. The folder is
    created if needed, and removed again on release if the lock was all it held.
    """
    out_dir = Path(out_dir).expanduser()
    key = out_dir.resolve()
    if key in _HELD:
        _HELD[key][0] += 1
        try:
            yield out_dir / LOCK
        finally:
            _HELD[key][0] -= 1
        return
    check_output_location(out_dir)  # before the lock file is created anywhere
    created = not out_dir.exists()
    path = _acquire(out_dir)
    _HELD[key] = [1, created]
    try:
        # What this process writes there is the sweep's; a file it would write over that
        # the sweep does not own (a user's roc.png) is moved aside first.
        record = read_record(out_dir)
        with journal(out_dir, owns=lambda rel: _is_sweep_file(rel, record)):
            yield path
    finally:
        del _HELD[key]
        _release(path)
        if created:
            with contextlib.suppress(OSError):
                out_dir.rmdir()  # only when empty: a sweep that never started


def _acquire(out_dir: Path) -> Path:
    path = out_dir / LOCK
    me = {"pid": os.getpid(), "host": socket.gethostname(), "start": _pid_start(os.getpid()),
          "since": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    check_folder_path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create results folder {out_dir}: "
                          f"{exc.strerror or exc}") from None
    for _ in range(3):
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            owner = _read_lock(path)
            if owner is None:
                continue  # released meanwhile: try again
            if _lock_is_live(owner):
                raise FolderBusyError(busy_message(out_dir, owner)) from None
            # Stale: moved aside first, so of two processes taking it over only one does.
            aside = path.with_name(f".{LOCK}.{os.getpid()}.stale")
            try:
                os.rename(path, aside)
            except FileNotFoundError:
                continue
            aside.unlink(missing_ok=True)
            warnings.warn(f"{out_dir}: taking over the lock of a sweep that is no longer "
                          f"running (pid {owner.get('pid')}, since {owner.get('since', '?')})",
                          HarnessWarning, stacklevel=3)
            continue
        except OSError as exc:
            raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(me, fh)
        return path
    raise FolderBusyError(f"results folder {out_dir}: its lock {path} keeps changing; "
                          "another sweep is starting in it, choose another --output")


def _release(path: Path) -> None:
    owner = _read_lock(path)
    if owner is not None and owner.get("pid") == os.getpid():
        with contextlib.suppress(OSError):
            path.unlink()
