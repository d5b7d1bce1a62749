"""An experiment's ``[common_grasp]`` section, run by `harness run CONFIG` into
``<results>/common/``: resumable, its files verified by their digests.

:func:`run_common_grasp_section` is the entry point. The outputs are those of
harness.experiment.common_grasp_output plus the ``common.json`` marker, written last with
each file's SHA-256: a finished output of the same config whose files match it is kept
by ``--resume``, anything else is computed again.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from harness.core.errors import ConfigError
from harness.experiment.common_grasp_output import COMMON_FILES

COMMON_DIR = "common"          # <results>/common/
COMMON_MARKER = "common.json"  # written last: the run finished; digests of its files


@dataclass(frozen=True)
class CommonGraspRun:
    """What :func:`run_common_grasp_section` did.

    Attributes:
        out_dir: the results folder.
        status: "ok" | "no_common".
        skipped: the finished output was verified and kept (--resume), not recomputed.
        line: one line for the user.
        wall_s: seconds the section took.
        rerun_reason: why a --resume computed it again ("" otherwise).
    """

    out_dir: Path
    status: str
    skipped: bool
    line: str
    wall_s: float
    rerun_reason: str = ""


def section_configs(cfg) -> tuple:
    """(PlanConfig, CommonGraspConfig, SceneConfig, ShakeConfig) of an ExperimentConfig's
    [common_grasp] section: one mu and cone_edges ([friction]), the seed ([sweep]); the
    validation's scene and shake from [simulation] / [disturbances], as the sweep's tasks
    get them."""
    if cfg.common_grasp is None:
        raise ConfigError("[common_grasp]: the config has no [common_grasp] section")
    mu, seed = float(cfg.friction.mu[0]), int(cfg.sweep.seed)
    config = cfg.common_grasp.replace(mu=mu, seed=seed)
    plan = config.plan_config(cone_edges=cfg.friction.cone_edges)
    return plan, config, cfg.scene_config(mu), cfg.shake_config(seed)


def _planned_names(cfg) -> list[str]:
    """Every file a [common_grasp] run may write, relative to the results folder
    (recorded as the sweep's before the run starts, so a run stopped midway leaves no
    foreign files)."""
    names = list(COMMON_FILES) + [COMMON_MARKER]
    names += [f"config_{k + 1}.png" for k in range(cfg.common_grasp.configs)]
    return [f"{COMMON_DIR}/{n}" for n in names]


def finished_output_problem(out_dir: str | Path, identity: str) -> str:
    """"" when ``<out_dir>/common`` holds a finished run of the config ``identity`` whose
    files match their recorded digests (SHA-256), else why it must be computed again."""
    import json

    from harness.experiment.results import verify_files
    cdir = Path(out_dir) / COMMON_DIR
    p = cdir / COMMON_MARKER
    if not p.is_file():
        return "no finished common output"
    try:
        m = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return f"{COMMON_MARKER} is unreadable"
    if not isinstance(m, dict) or m.get("config") != identity:
        return "its marker names another config"
    if m.get("status") not in ("ok", "no_common"):
        return f"its marker says {m.get('status')!r}"
    digests = m.get("files")
    if not isinstance(digests, dict) or not digests:
        return "its marker has no file digests"
    return verify_files({k: cdir / k for k in digests}, digests)


def run_common_grasp_section(cfg, out_dir: str | Path | None = None, *, resume: bool = False,
                             overwrite: bool = False, own_folder: bool = True,
                             progress: Callable[[str], None] | None = None,
                             command: list[str] | None = None) -> CommonGraspRun:
    """Run an experiment's [common_grasp] search into ``<out_dir>/common/`` (default
    ``cfg.results_dir``): common.csv, configs.csv, best.csv, common.md, config_K.png and
    the ``common.json`` marker (written last, with each file's SHA-256).

    own_folder: no grasp sweep ran before in this call, so the results folder's rules
    (harness.experiment.results.plan_folder: foreign files, another config, --resume,
    --overwrite) are applied here, and config.toml / provenance.json are written. With
    ``resume`` a finished output of the same config whose files match the marker is kept;
    anything else is recomputed. No configuration grasping two or more objects is an
    answer (status "no_common", the reason in common.md), not an error.
    """
    import datetime

    from harness.experiment.results import plan_folder, seal_folder

    say = progress or (lambda s: None)
    out_dir = Path(out_dir).expanduser() if out_dir is not None else cfg.results_dir
    ident = cfg.identity()
    t0 = time.perf_counter()
    folder = plan_folder(out_dir, ident, resume=resume, overwrite=overwrite) if own_folder \
        else None
    why = finished_output_problem(out_dir, ident) if resume else ""
    if resume and not why:
        return CommonGraspRun(out_dir, _marker_status(out_dir), True,
                              f"common: verified the finished output in "
                              f"{out_dir / COMMON_DIR}", time.perf_counter() - t0)
    plan, config, scene, shake = section_configs(cfg)
    objects = _load_objects(cfg)
    cdir = _start_output(cfg, out_dir, folder, ident)
    if resume and why:
        say(f"common: computing again ({why})")
    start = datetime.datetime.now(datetime.UTC)
    if own_folder:
        _write_resolved_config(cfg, out_dir, ident)
    written, status, line, stats, timings = _search_and_write(
        objects, config, plan, scene, shake, cdir, say, t0)
    _write_marker(cdir, ident, status, objects, written, stats, timings, start)
    wall = time.perf_counter() - t0
    if own_folder:
        from harness.experiment.provenance import write_provenance
        write_provenance(cfg, out_dir, start=start, command=command, kind="common",
                         tasks=0, ran=0, skipped=0, failed=0, wall_s=wall)
    seal_folder(out_dir, ident)      # (keeps the digests of a sweep's merged tables)
    return CommonGraspRun(out_dir, status, False, f"{line}; {wall:.1f} s; files in {cdir}",
                          wall, rerun_reason=why)


def _load_objects(cfg) -> list:
    from harness.geometry.loading import load_object
    return [load_object(cfg.object_source(n), scale=cfg.objects.scale,
                        density=cfg.objects.density) for n in cfg.common_grasp_objects]


def _start_output(cfg, out_dir: Path, folder, ident: str) -> Path:
    """Apply the folder's plan (own folder), record the run as "running" with every file
    it may write, and remove the previous output -> ``<out_dir>/common``."""
    import sys

    from harness.experiment.results import read_record, remove_planned, write_record
    if folder is not None:
        if folder.mode == "overwrite" and folder.remove:
            print(f"harness run: {folder.describe_removal()}", file=sys.stderr, flush=True)
        for note in folder.notes:
            print(f"harness run: {note}", file=sys.stderr, flush=True)
        remove_planned(folder)
    cdir = out_dir / COMMON_DIR
    cdir.mkdir(parents=True, exist_ok=True)
    previous = (read_record(out_dir) or {}).get("files", [])
    write_record(out_dir, ident, "running",
                 files=sorted({f for f in previous if (out_dir / f).exists()}
                              | set(_planned_names(cfg))))
    # The marker goes first, then the old outputs: a run stopped midway is never trusted.
    for old in [cdir / COMMON_MARKER, *cdir.glob("config_*.png"),
                *(cdir / n for n in COMMON_FILES)]:
        old.unlink(missing_ok=True)
    return cdir


def _write_resolved_config(cfg, out_dir: Path, ident: str) -> None:
    from harness.core.io import write_atomic
    from harness.experiment.toml_io import to_toml
    write_atomic(out_dir / "config.toml",
                 to_toml(cfg, header=f"resolved config of {cfg.sweep.name!r} "
                                     f"(identity {ident})"))


def _search_and_write(objects, config, plan, scene, shake, cdir: Path, say, t0: float
                      ) -> tuple[list[Path], str, str, dict, dict]:
    """Run the search and write its outputs -> (paths written, status, line, stats,
    timings); no common grasp writes common.md saying why."""
    from harness.core.io import write_atomic
    from harness.experiment.common_grasp import run_common_grasp
    from harness.experiment.common_grasp_output import (
        no_common_markdown,
        write_common_grasp,
    )
    from harness.planners.common_grasp import NoCommonGraspError
    try:
        outcome = run_common_grasp(objects, config, plan, scene=scene, shake=shake,
                                   progress=lambda s: say("common: " + s), wording="config")
    except NoCommonGraspError as exc:
        write_atomic(cdir / "common.md", no_common_markdown([o.name for o in objects], exc))
        return ([cdir / "common.md"], "no_common", f"common: {exc}", {},
                {"total_s": time.perf_counter() - t0})
    written = write_common_grasp(outcome, cdir, pictures=config.pictures)
    r = outcome.result
    if r.common:
        line = (f"common: {len(r.common)} configuration(s) common to "
                f"{', '.join(r.names)}; best min eps {r.common[0].min_eps:.3f}")
    else:
        line = (f"common: no configuration grasps all of {', '.join(r.names)}; greedy "
                f"cover of {len(r.cover)}")
    return written, "ok", line, dict(r.stats), dict(outcome.timings)


def _write_marker(cdir: Path, ident: str, status: str, objects, written: list[Path],
                  stats: dict, timings: dict, start) -> None:
    from harness.core.io import write_json_atomic
    from harness.experiment.results import file_digest
    marker = {"config": ident, "status": status, "objects": [o.name for o in objects],
              "files": {p.name: file_digest(p) for p in written},
              "stats": {k: (float(v) if isinstance(v, float) else v)
                        for k, v in stats.items()},
              "timings": timings, "start": start.isoformat()}
    write_json_atomic(marker, cdir / COMMON_MARKER)


def _marker_status(out_dir: Path) -> str:
    import json
    try:
        return str(json.loads((out_dir / COMMON_DIR / COMMON_MARKER).read_text())["status"])
    except (OSError, ValueError, KeyError, TypeError):
        return "unknown"
