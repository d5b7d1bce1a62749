"""The results folder the report reads: are its tables the ones the sweep wrote?

``harness report DIR`` must not report damaged tables. What the folder records:

* ``sweep.json`` (harness.experiment.results): the sweep's state (``running`` while tasks
  run, ``done`` once the merge and the report are written) and the files it wrote;
* ``tasks/<task_id>.json``: each task's marker, with the rows and SHA-256 of its task
  files (the merged grasps.csv / trials.csv are their concatenation, in task order);
* ``report.json`` ``tables``: rows, bytes and SHA-256 of every table the last report
  read (the first report is written by ``harness run`` right after the merge).

:func:`verify_folder` refuses (:class:`DamagedResultsError`) an unfinished sweep (state
``running``, or task markers without merged tables), a table the record lists that is
missing, a table truncated mid-row (no final newline, or a row with too few fields), a
grasps.csv / trials.csv whose row count is not the sum of its ok tasks' rows, and a
table whose digest differs from the one the last report recorded. Each message names
the file and the fix: ``harness run CONFIG --resume`` re-merges the tables from the
verified task files (and re-runs tasks whose files are damaged).
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

from harness.core.errors import OutputError
from harness.experiment.results import RECORD, TASKS_DIR, file_digest, read_record

# The tables a sweep's merge writes (harness.experiment.merge.merge_results).
TABLES = ("grasps.csv", "trials.csv", "summary.csv", "timings.csv", "task_errors.csv")
# Tables concatenated from the task files: their rows are the ok tasks' rows.
TASK_TABLES = {"grasps.csv": "grasps", "trials.csv": "trials"}


class DamagedResultsError(OutputError):
    """A results folder whose tables are unfinished, missing or not the sweep's."""


def _fix(out_dir: Path) -> str:
    return (f"rebuild them with harness run {out_dir / 'config.toml'} --resume --output "
            f"{out_dir} (it re-merges the tables from the verified task files)")


def table_digests(out_dir: Path) -> dict[str, dict]:
    """rows / bytes / sha256 of each table present (report.json records them)."""
    return {t: file_digest(out_dir / t) for t in TABLES if (out_dir / t).is_file()}


def _markers(out_dir: Path) -> list[dict]:
    tdir = out_dir / TASKS_DIR
    out = []
    for p in sorted(tdir.glob("*.json")) if tdir.is_dir() else []:
        try:
            m = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            m = None
        out.append(m if isinstance(m, dict) else {})
    return out


def _truncated(path: Path) -> str:
    """'' when the CSV ends at a row boundary with every row complete, else why not."""
    data = path.read_bytes()
    if not data:
        return ""
    if not data.endswith(b"\n"):
        return "ends mid-row (no final newline: truncated)"
    rows = csv.reader(io.StringIO(data.decode("utf-8", errors="replace")))
    try:
        width = len(next(rows))
        for i, r in enumerate(rows, 2):
            if len(r) != width:
                return f"row {i} has {len(r)} of {width} fields (truncated or edited)"
    except csv.Error as exc:
        return f"is not valid CSV ({exc})"
    return ""


def verify_folder(out_dir: str | Path) -> list[str]:
    """Raise :class:`DamagedResultsError` unless ``out_dir`` holds a finished sweep's
    intact tables; return notes on what could not be checked (an older folder)."""
    out_dir = Path(out_dir)
    rec = read_record(out_dir)
    markers = _markers(out_dir)
    state = rec.get("state") if rec else None
    # any recorded state but "done" (running, interrupted, ...) is a sweep not finished
    if (rec is not None and state != "done") or \
            (rec is None and markers and not (out_dir / "grasps.csv").exists()):
        raise DamagedResultsError(
            f"{out_dir} holds an unfinished sweep ({len(markers)} task(s) done, state "
            f"{state or 'unknown'!r} in {RECORD}): finish it with harness run CONFIG "
            f"--resume --output {out_dir} (it keeps the finished tasks), then the report "
            "is written")
    if rec is None:
        return [f"no {RECORD}: the tables could not be verified (a folder of an older "
                "harness, or not written by harness run)"]
    listed = set(rec.get("files") or ())
    for t in TABLES:
        if t in listed and not (out_dir / t).is_file():
            raise DamagedResultsError(
                f"{out_dir / t} is missing, though {RECORD} records it (state {state!r}: "
                f"the sweep finished and wrote it); {_fix(out_dir)}")
    if not (out_dir / "grasps.csv").is_file():
        return []  # a common-grasp folder, or one with no tables (write_report says so)
    for t in TABLES:
        p = out_dir / t
        if p.is_file() and (why := _truncated(p)):
            raise DamagedResultsError(f"{p} {why}; {_fix(out_dir)}")
    ok = [m for m in markers if m.get("status") == "ok" and
          (not rec.get("config") or m.get("config") == rec.get("config"))]
    timings = out_dir / "timings.csv"
    failed = set()
    if timings.is_file():
        with timings.open(newline="", encoding="utf-8") as fh:
            failed = {r.get("task_id") for r in csv.DictReader(fh)
                      if r.get("status") != "ok"}
    for t, key in TASK_TABLES.items():
        want = [m.get("files", {}).get(key, {}).get("rows") for m in ok
                if m.get("task_id") not in failed]
        if not want or any(not isinstance(w, int) for w in want):
            continue
        got = file_digest(out_dir / t)["rows"]
        # a merge without any task rows writes a header-only table
        if got != sum(want):
            raise DamagedResultsError(
                f"{out_dir / t} has {got} rows; its {len(want)} ok task(s) recorded "
                f"{sum(want)} in their markers (tasks/*.json): the table is damaged or "
                f"incomplete; {_fix(out_dir)}")
    # the digests the sweep recorded when it sealed the folder, then those of the last
    # report (a folder sealed by an older harness has only the latter)
    recorded = {**_report_tables(out_dir), **(rec.get("tables") or {})}
    for t, want in recorded.items():
        p = out_dir / t
        if t not in TABLES or not isinstance(want, dict) or not p.is_file():
            continue
        got = file_digest(p)
        if got["sha256"] != want.get("sha256"):
            raise DamagedResultsError(
                f"{p} changed since the sweep wrote it ({got['rows']} rows, "
                f"{got['bytes']} bytes; the folder records {want.get('rows')} rows, "
                f"{want.get('bytes')} bytes and another SHA-256); {_fix(out_dir)}")
    return []


def _report_tables(out_dir: Path) -> dict:
    try:
        rep = json.loads((out_dir / "report.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    tables = rep.get("tables") if isinstance(rep, dict) else None
    return tables if isinstance(tables, dict) else {}
