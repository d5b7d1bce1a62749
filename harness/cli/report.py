"""`harness report DIR`: recompute report.md and the plots from a sweep's tables."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("report", help="write report.md and plots for a results folder")
    p.add_argument("dir", help="results folder of a sweep (results/<name>)")
    p.set_defaults(handler=run)


def run(args) -> int:
    from pathlib import Path

    from harness.core.errors import HarnessError
    from harness.experiment.report import write_report
    from harness.experiment.results import read_record
    out = Path(args.dir)
    if not out.exists():
        raise HarnessError(f"{out}: no such folder; give the results folder of a sweep "
                           "(harness run CONFIG writes results/<name>/ and prints it)")
    if out.is_dir() and not (out / "grasps.csv").exists():
        # An interrupted or still running sweep: its tasks are there, the merged tables
        # are not (they are written when the last task is done).
        rec = read_record(out) or {}
        done = len(list((out / "tasks").glob("*.json"))) if (out / "tasks").is_dir() else 0
        if rec.get("state") or done:
            raise HarnessError(f"{out} holds an unfinished sweep ({done} task(s) done, "
                               f"state {rec.get('state', 'unknown')!r}): finish it with "
                               f"harness run CONFIG --resume --output {out} (it keeps the "
                               "finished tasks), then the report is written")
    nums = write_report(out)
    print(f"{Path(args.dir) / 'report.md'}: {nums['grasps']} grasps, {nums['trials']} trials, "
          f"{len(nums['plots'])} plots")
    return 0
