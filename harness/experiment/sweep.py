"""Experiment sweeps: config → tasks → executor (local processes | Dask) → results tables.

A task is one (object, strategy, mu, repetition), run by
:func:`harness.experiment.pipeline.run_task` (sample, plan, score, decompose, shake). The
first task of each object is submitted first, so objects are decomposed (CoACD, cached on
disk, one process per object at a time) in parallel on the workers. A task writes its rows to
``<results>/tasks/<task_id>.grasps.csv`` and ``.trials.csv`` (temp file + rename), then a
``<task_id>.json`` marker, last. A task counts as finished only when its marker exists, so
a task killed mid-write leaves at most a temp file, which is ignored and overwritten.
``--resume`` skips finished tasks whose files still match the row counts and SHA-256 in
their marker (anything else is re-run; failed ones are retried).

The results folder belongs to one sweep (harness.experiment.results): a sweep writes into a
new or empty folder, its own folder with ``--resume``, or a previous sweep's folder with
``--overwrite`` (which lists what it removes); files no sweep wrote are never removed. The
folder is only inspected until the config is valid and the executor has started; only then
is anything removed. Over ``TASK_LIMIT`` tasks a sweep needs ``yes=True`` (``--yes``), and
at most a few tasks per worker are queued at a time, so a huge sweep does not fill the
parent's memory with futures.

Determinism: each task's randomness comes from ``SeedSequence(sweep.seed,
spawn_key=<sha256 of the task identity>)`` (never Python's ``hash()``, which is salted per
process), and the planner stops on its deterministic budget (``planner.max_iterations``
/ ``max_grasps``; the time limit is only a safety cap, and a task that hits it is flagged
with ``stopped_by = "time_limit"`` in timings.csv and counted in summary.csv). The merged tables
are sorted by task order (config order of objects, strategies, mu, repetitions), then
``grasp_id`` / ``disturbance_id``, so grasps.csv, trials.csv and summary.csv are
byte-identical whatever the executor, the worker count or the order tasks finish in.
Wall-clock columns (planning, scoring, shaking times) change from run to run and live
only in ``timings.csv``, which is not part of that promise.

Interruption: while a sweep runs, SIGINT (Ctrl-C) and SIGTERM (``kill``, ``docker stop``)
stop it cleanly. Workers ignore SIGINT (a Ctrl-C reaches the whole process group, and each
worker printed its own traceback); the parent terminates them, the queued tasks are
dropped, ``sweep.json`` says ``"interrupted"``, and :class:`~harness.core.errors.Interrupted`
carries the one line saying what was kept (finished tasks) and how to go on (``--resume``).
The results folder is locked for the sweep's life (:func:`~harness.experiment.results.
folder_lock`, re-entrant: a caller that writes more afterwards, the report, holds it too).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sys
import threading
import time
import traceback
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from harness.core import errors
from harness.core.errors import ConfigError, HarnessWarning, Interrupted, OutputError
from harness.core.io import write_atomic, write_csv_atomic, write_json_atomic
from harness.core.seeds import stable_key
from harness.experiment import pipeline
from harness.experiment.config import ExperimentConfig, to_toml
from harness.experiment.pipeline import TASK_COLUMNS, TaskSpec
from harness.experiment.results import (
    OutputFolderError,
    file_digest,
    folder_files,
    folder_lock,
    plan_folder,
    read_record,
    remove_planned,
    verify_files,
    write_record,
)
from harness.planners import STOP_TIME

TASKS_DIR = "tasks"
# A sweep of more tasks needs --yes: 10^6 tasks took 2.5 GB in the parent after 45 s with an
# ETA of 57 h (issue 11); 10^5 tasks of the quickstart config are already a day of work.
TASK_LIMIT = 100_000
# Tasks queued per worker at a time (the rest are submitted as these finish).
QUEUE_PER_WORKER = 4
# A task whose process-pool worker died (the pool breaks) is run again this many times.
POOL_RETRIES = 2
TASK_FILES = ("grasps", "trials")
BOOTSTRAP_SAMPLES = 1000
# Folders of the repository (beside the package) that results may never be written into.
SOURCE_DIRS = ("harness", "tests", "models", "docs", "experiments", "benchmarks")
PACKAGES = ("numpy", "scipy", "mujoco", "coacd", "trimesh", "pandas", "matplotlib", "dask",
            "distributed", "grasp-harness")


# ---------------------------------------------------------------------------------------
# tasks and their seeds
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Task:
    """One unit of work: an object, a strategy, a mu (the sweep axis) and a repetition."""

    index: int          # position in the enumeration (the merge order)
    object: str         # as written in the config (built-in name, model name or mesh path)
    object_name: str    # the name in the tables (the name or the file's stem)
    strategy: str
    mu: float
    repetition: int
    source: str = ""    # cfg.object_source(object): the resolved mesh path, or the name

    @property
    def spec(self) -> TaskSpec:
        return TaskSpec(self.object, self.object_name, self.strategy, self.mu,
                        self.repetition, source=self.source or None)

    @property
    def task_id(self) -> str:
        return self.spec.task_id

    @property
    def identity(self) -> str:
        return self.spec.identity

    def seed_sequence(self, seed: int) -> np.random.SeedSequence:
        """SeedSequence from the sweep seed and a stable hash of the task's identity."""
        return self.spec.seed_sequence(seed)


def count_tasks(cfg: ExperimentConfig) -> int:
    """object × strategy × mu × repetition, without building the tasks."""
    return (len(cfg.objects.names) * len(cfg.planner.strategies) * len(cfg.friction.mu)
            * int(cfg.sweep.repetitions))


def enumerate_tasks(cfg: ExperimentConfig) -> list[Task]:
    """object × strategy × mu × repetition, in config order."""
    tasks = []
    for obj in cfg.objects.names:
        name, source = Path(obj).stem, cfg.object_source(obj)
        for strategy in cfg.planner.strategies:
            for mu in cfg.friction.mu:
                for rep in range(cfg.sweep.repetitions):
                    tasks.append(Task(len(tasks), obj, name, strategy, float(mu), rep,
                                      source))
    return tasks


# ---------------------------------------------------------------------------------------
# one task (runs in a worker process)
# ---------------------------------------------------------------------------------------
def task_paths(out_dir: Path, task: Task) -> dict[str, Path]:
    base = Path(out_dir) / TASKS_DIR / task.task_id
    return {"grasps": base.with_name(base.name + ".grasps.csv"),
            "trials": base.with_name(base.name + ".trials.csv"),
            "marker": base.with_name(base.name + ".json")}


def run_task(cfg: ExperimentConfig, task: Task, out_dir: str | Path) -> dict:
    """Run one task (harness.experiment.pipeline.run_task); write its rows and marker;
    return the marker dict.

    Never raises for a failing task: the error and its traceback go into the marker
    (``status = "error"``) and the sweep goes on.
    """
    out_dir = Path(out_dir)
    paths = task_paths(out_dir, task)
    paths["marker"].parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    marker = {"task_id": task.task_id, "index": task.index, "config": cfg.identity(),
              "object": task.object_name, "strategy": task.strategy, "mu": task.mu,
              "repetition": task.repetition, "pid": os.getpid()}
    caught: list[warnings.WarningMessage] = []
    try:
        # The harness's own warnings (mesh repaired, CoACD volume off) go into the marker
        # and the parent issues each once, in the CLI's one-line form: a worker that
        # printed them itself showed each twice, once as Python's raw two-line text.
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", HarnessWarning)
            res = pipeline.run_task(cfg, task.spec, lock_dir=out_dir / TASKS_DIR)
        write_csv_atomic(res.grasps, paths["grasps"])
        write_csv_atomic(res.trials, paths["trials"])
        marker.update(res.info)
        # Row counts and checksums: --resume and the merge trust a task only while its
        # files still match them.
        marker["files"] = {k: file_digest(paths[k]) for k in TASK_FILES}
        marker["status"] = "ok"
    except Exception as exc:  # a failing task is recorded, the sweep goes on
        marker.update(status="error", error=f"{type(exc).__name__}: {exc}",
                      traceback=traceback.format_exc(limit=20))
    seen = set()
    for w in caught:
        if issubclass(w.category, HarnessWarning):
            seen.add((w.category.__name__, str(w.message)))
        else:  # anything else keeps Python's own handling
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    marker["warnings"] = [{"category": c, "message": m} for c, m in sorted(seen)]
    marker["total_s"] = time.perf_counter() - t0
    write_json_atomic(marker, paths["marker"])
    return marker


def task_warnings(marker: dict) -> list[tuple[type[HarnessWarning], str]]:
    """(category, text) of the harness warnings a task recorded, without repeats: those
    caught while it ran, and its decomposition's (also when the marker predates them)."""
    out: dict[str, type[HarnessWarning]] = {}
    for w in marker.get("warnings") or ():
        cat = getattr(errors, str(w.get("category")), HarnessWarning)
        if not (isinstance(cat, type) and issubclass(cat, HarnessWarning)):
            cat = HarnessWarning
        out.setdefault(str(w.get("message")), cat)
    for text in marker.get("decomposition_warnings") or ():
        out.setdefault(str(text), errors.DecompositionWarning)
    return [(cat, text) for text, cat in out.items()]


def _init_worker() -> None:
    """Process-pool initializer: harness warnings outside a task are not printed raw by
    the worker either (a task's own are recorded in its marker, see :func:`run_task`).

    SIGINT is ignored: Ctrl-C reaches every process of the terminal's process group, and
    each worker printed a KeyboardInterrupt traceback (60-80 lines for 2 workers) and
    went on with its task. The parent stops the workers (SIGTERM, whose default action
    ends them silently; see _Executor.terminate).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    warnings.filterwarnings("ignore", category=HarnessWarning)


def _execute(cfg: ExperimentConfig, task: Task, out_dir: str) -> dict:
    """Top-level function the executors pickle (process pool and Dask)."""
    return run_task(cfg, task, out_dir)


# ---------------------------------------------------------------------------------------
# progress: a bar with ETA on a terminal, plain log lines otherwise
# ---------------------------------------------------------------------------------------
def _fmt_s(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else \
        f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s"


class Progress:
    """Counts finished tasks. ETA = median task time x remaining tasks / workers.

    The median, not the mean: the first task of each object also decomposes it (CoACD,
    seconds to minutes on the first use, then cached), which would inflate a mean-based
    ETA at the start of a sweep by minutes.
    """

    # Not on a terminal (a log file, CI, nohup): one newline-terminated line per task at
    # most every LOG_EVERY_S seconds or LOG_EVERY_FRACTION of the sweep, and for every
    # failed task and the last one (10^5 tasks were 10^5 lines).
    LOG_EVERY_S = 10.0
    LOG_EVERY_FRACTION = 0.1

    def __init__(self, total: int, skipped: int = 0, stream=None, enabled: bool = True,
                 workers: int = 1):
        self.total, self.done, self.failed = total, skipped, 0
        self._logged_at, self._logged_step = -np.inf, -1
        self.workers = max(1, int(workers))
        self.durations: list[float] = []
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.tty = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0 = time.monotonic()

    def eta(self) -> str:
        if not self.durations:
            return "?"
        per = float(np.median(self.durations))
        return _fmt_s(per * (self.total - self.done) / self.workers)

    def update(self, marker: dict) -> None:
        self.done += 1
        if marker.get("total_s"):
            self.durations.append(float(marker["total_s"]))
        ok = marker.get("status") == "ok"
        self.failed += not ok
        if not self.enabled:
            return
        elapsed = _fmt_s(time.monotonic() - self.t0)
        fail = f", {self.failed} failed" if self.failed else ""
        if self.tty:
            width = 30
            fill = int(width * self.done / max(self.total, 1))
            self.stream.write(f"\r[{'#' * fill}{'.' * (width - fill)}] {self.done}/"
                              f"{self.total} tasks{fail}  elapsed {elapsed}  ETA {self.eta()} ")
            if self.done >= self.total:
                self.stream.write("\n")
        else:
            now = time.monotonic()
            step = int(self.done / max(self.total, 1) / self.LOG_EVERY_FRACTION)
            if ok and self.done < self.total and step == self._logged_step \
                    and now - self._logged_at < self.LOG_EVERY_S:
                return
            self._logged_at, self._logged_step = now, step
            what = "ok" if ok else f"FAILED ({marker.get('error', '?')})"
            self.stream.write(f"harness run: [{self.done}/{self.total}] {marker['task_id']} "
                              f"{what} {marker.get('total_s', 0):.1f}s, elapsed {elapsed}, "
                              f"ETA {self.eta()}\n")
        self.stream.flush()

    def log(self, text: str) -> None:
        if self.enabled:
            if self.tty:
                self.stream.write("\r\033[K")
            self.stream.write(f"harness run: {text}\n")
            self.stream.flush()


# ---------------------------------------------------------------------------------------
# executors
# ---------------------------------------------------------------------------------------
def default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


class _Executor:
    """A started executor: in-process (1 worker), a process pool, or a Dask client.

    Started before anything in the results folder is touched, so a bad ``--scheduler``
    costs nothing. Tasks are queued a few per worker at a time (``QUEUE_PER_WORKER``).
    """

    def __init__(self, kind: str, workers: int, scheduler: str | None):
        self.kind, self.workers, self.scheduler = kind, workers, scheduler
        self.pool = self.client = self.cluster = None
        if kind == "dask":
            self._start_dask()
        elif workers > 1:
            self.pool = self._new_pool()

    def _new_pool(self):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor
        method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        return ProcessPoolExecutor(max_workers=self.workers, mp_context=mp.get_context(method),
                                   initializer=_init_worker)

    def _start_dask(self) -> None:
        import logging

        from distributed import Client, LocalCluster
        if self.scheduler:
            try:
                # An unknown scheme is refused before a Client is built (a failed Client
                # leaves distributed's event loop unusable for the rest of the process).
                from distributed.comm.addressing import parse_address
                from distributed.comm.registry import get_backend
                get_backend(parse_address(self.scheduler)[0])
                self.client = Client(self.scheduler, timeout="30s")
            except Exception as exc:  # unparsable address, refused, timed out
                msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
                raise ConfigError(f"--scheduler {self.scheduler!r}: cannot connect to a Dask "
                                  f"scheduler ({type(exc).__name__}{': ' + msg if msg else ''})"
                                  "; give the address of a running one, e.g. "
                                  "tcp://host:8786") from None
            return
        # The worker processes are started with SIGINT ignored, which they inherit (a
        # Python started with SIGINT ignored keeps it so): a Ctrl-C to the process group
        # printed 98 lines of tracebacks from the Dask workers and nannies.
        with _sigint_ignored():
            self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1,
                                        processes=True, dashboard_address=None,
                                        silence_logs=logging.ERROR)
            self.client = Client(self.cluster)

    def run(self, cfg, tasks: list[Task], out_dir: Path, on_done) -> None:
        window = max(1, self.workers * QUEUE_PER_WORKER)
        if self.client is not None:
            self._run_dask(cfg, tasks, out_dir, on_done, window)
        elif self.pool is not None:
            self._run_pool(cfg, tasks, out_dir, on_done, window)
        else:  # in-process: no pickling, easy to debug, same code path per task
            for t in tasks:
                on_done(t, run_task(cfg, t, out_dir))

    def _run_pool(self, cfg, tasks, out_dir, on_done, window) -> None:
        """Run tasks on the process pool; a worker that dies (SIGKILL, out of memory)
        breaks the whole pool, so the pool is restarted and every task that was still
        pending is submitted again, up to ``POOL_RETRIES`` times per task (the culprit
        cannot be told apart from the tasks that merely shared its pool)."""
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool
        queue = list(reversed(tasks))
        attempts: dict[str, int] = {}
        pending = {}

        def submit_next() -> None:
            if queue:
                t = queue.pop()
                attempts[t.task_id] = attempts.get(t.task_id, 0) + 1
                pending[self.pool.submit(_execute, cfg, t, str(out_dir))] = t

        for _ in range(window):
            submit_next()
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            broken = []
            for fut in finished:
                t = pending.pop(fut)
                if isinstance(fut.exception(), BrokenProcessPool) \
                        and attempts[t.task_id] <= POOL_RETRIES:
                    broken.append(t)
                    continue
                on_done(t, _result_or_error(fut, t))
            if broken:  # every future of a broken pool fails: restart, resubmit them all
                broken += list(pending.values())
                pending.clear()
                self.pool.shutdown(wait=False, cancel_futures=True)
                self.pool = self._new_pool()
                queue.extend(reversed(sorted(broken, key=lambda t: t.index)))
                for _ in range(window):
                    submit_next()
                continue
            for _ in finished:
                submit_next()

    def _run_dask(self, cfg, tasks, out_dir, on_done, window) -> None:
        from distributed import as_completed
        queue = iter(tasks)
        by_key: dict[str, Task] = {}
        ac = as_completed()

        def submit_next() -> None:
            t = next(queue, None)
            if t is not None:
                fut = self.client.submit(
                    _execute, cfg, t, str(out_dir), pure=False,
                    key=f"harness-{t.task_id}-{os.getpid()}-{time.time_ns()}")
                by_key[fut.key] = t
                ac.add(fut)

        for _ in range(window):
            submit_next()
        for fut in ac:
            t = by_key.pop(fut.key)
            on_done(t, _result_or_error(fut, t))
            submit_next()

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self.pool = self.client = self.cluster = None

    def terminate(self, grace_s: float = 2.0) -> None:
        """Stop now (interrupted): queued tasks dropped, running ones killed, every
        worker process gone. A worker killed mid-write leaves at most a temp file
        (removed by --resume); its task has no marker, so it runs again."""
        children = _child_processes()
        if self.pool is not None:
            procs = list((getattr(self.pool, "_processes", None) or {}).values())
            self.pool.shutdown(wait=False, cancel_futures=True)
            for proc in procs:  # SIGTERM: its default action ends a worker silently
                with contextlib.suppress(Exception):
                    proc.terminate()
            deadline = time.monotonic() + grace_s
            for proc in procs:
                with contextlib.suppress(Exception):
                    proc.join(max(0.0, deadline - time.monotonic()))
                    if proc.is_alive():
                        proc.kill()
                        proc.join(1.0)
        if self.client is not None or self.cluster is not None:
            import logging
            # A cluster closed under running tasks logs its workers' deaths: not news here.
            for name in ("distributed", "tornado", "asyncio"):
                logging.getLogger(name).setLevel(logging.CRITICAL + 1)
            if self.client is not None and self.cluster is not None:
                with contextlib.suppress(Exception):
                    self.client.close(timeout=grace_s)
            with contextlib.suppress(Exception):
                if self.cluster is not None:
                    self.cluster.close(timeout=grace_s)
                else:  # a remote scheduler's workers are not ours: our tasks are cancelled
                    self.client.cancel(list(self.client.futures.values()), force=True)
                    self.client.close(timeout=grace_s)
        self.pool = self.client = self.cluster = None
        _kill_processes(children, grace_s)


@contextlib.contextmanager
def _sigint_ignored():
    """SIGINT ignored while child processes are started (they inherit it), then restored."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _child_processes() -> list:
    """This process's descendants (psutil, a dependency of distributed), or []."""
    try:
        import psutil
        return psutil.Process().children(recursive=True)
    except Exception:  # pragma: no cover - psutil missing or /proc unreadable
        return []


def _kill_processes(procs: list, grace_s: float) -> None:
    """SIGTERM, then SIGKILL after ``grace_s``, for the processes still alive; never the
    multiprocessing helpers (resource tracker, forkserver), which exit with this process
    and whose killing would print warnings."""
    try:
        import psutil
    except ImportError:  # pragma: no cover - comes with distributed
        return
    procs = [p for p in procs if not _is_mp_helper(p)]
    for p in procs:
        with contextlib.suppress(psutil.Error):
            p.terminate()
    _, alive = psutil.wait_procs(procs, timeout=grace_s)
    for p in alive:
        with contextlib.suppress(psutil.Error):
            p.kill()
    psutil.wait_procs(alive, timeout=1.0)


def _is_mp_helper(proc) -> bool:
    try:
        cmd = " ".join(proc.cmdline())
    except Exception:
        return False
    return "multiprocessing.resource_tracker" in cmd or "multiprocessing.forkserver" in cmd


@contextlib.contextmanager
def _stop_on_signals():
    """SIGINT and SIGTERM raise :class:`Interrupted` in the main thread (once: a second
    signal while the sweep cleans up is ignored, so the cleanup finishes)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    sigs = (signal.SIGINT, signal.SIGTERM)

    def handler(signum, frame):
        for s in sigs:
            signal.signal(s, signal.SIG_IGN)
        raise Interrupted(signum)

    old = {s: signal.signal(s, handler) for s in sigs}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _result_or_error(fut, task: Task) -> dict:
    """The worker's marker, or an error marker when the worker itself died."""
    try:
        return fut.result()
    except Exception as exc:
        return {"task_id": task.task_id, "index": task.index, "status": "error",
                "error": f"worker failed: {type(exc).__name__}: {exc}", "total_s": 0.0}


# ---------------------------------------------------------------------------------------
# the sweep
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepResult:
    out_dir: Path
    tasks: int
    ran: int
    skipped: int       # finished earlier and verified (files match their marker)
    failed: int
    wall_s: float
    rerun: int = 0     # finished earlier, but their files no longer matched: run again
    removed: int = 0   # files of a previous sweep removed by overwrite=True

    @property
    def verified(self) -> int:
        return self.skipped

    def summary_line(self) -> str:
        """The final line: tasks verified, re-run, failed."""
        return (f"{self.tasks} tasks: {self.verified} verified, {self.rerun} re-run, "
                f"{self.ran - self.rerun} run, {self.failed} failed")


def finished_markers(out_dir: Path, tasks: list[Task]) -> dict[str, dict]:
    """Markers of the tasks that finished (ok or error) in an earlier run."""
    done = {}
    for t in tasks:
        p = task_paths(out_dir, t)
        if p["marker"].is_file():
            try:
                m = json.loads(p["marker"].read_text())
            except (OSError, ValueError):
                continue  # unreadable marker: run the task again
            if isinstance(m, dict):
                done[t.task_id] = m
    return done


def task_file_problem(out_dir: Path, task: Task, marker: dict) -> str:
    """"" when an ok task's files match its marker (rows, bytes, SHA-256), else why not."""
    paths = task_paths(out_dir, task)
    return verify_files({k: paths[k] for k in TASK_FILES}, marker.get("files"))


def run_sweep(cfg: ExperimentConfig, *, out_dir: str | Path | None = None,
              workers: int | None = None, executor: str | None = None,
              scheduler: str | None = None, resume: bool = False, overwrite: bool = False,
              yes: bool = False, task_limit: int = TASK_LIMIT, progress: bool = True,
              command: list[str] | None = None) -> SweepResult:
    """Run every task of ``cfg`` (skipping verified finished ones with ``resume``), merge.

    Raises before touching the results folder when the folder belongs to someone else
    (:class:`~harness.experiment.results.OutputFolderError`), the sweep is over
    ``task_limit`` tasks without ``yes``, or the executor cannot start.

    The folder is locked (:func:`~harness.experiment.results.folder_lock`) from before it
    is inspected until the merge is written; a live owner's folder raises
    :class:`~harness.experiment.results.FolderBusyError`. SIGINT and SIGTERM stop the
    workers and raise :class:`~harness.core.errors.Interrupted` (its ``message`` says what
    was kept), with ``sweep.json`` in state ``"interrupted"``.
    """
    out_dir = Path(out_dir).expanduser() if out_dir is not None else cfg.results_dir
    executor = executor or ("dask" if scheduler else cfg.sweep.executor)
    scheduler = scheduler if scheduler is not None else cfg.sweep.scheduler
    workers = workers or cfg.sweep.workers or default_workers()
    if workers < 1:
        raise ConfigError(f"--workers: {workers} is out of range; allowed: 0 (one per core) "
                          "or an integer >= 1")
    if executor not in ("local", "dask"):
        raise ConfigError(f"executor {executor!r} unknown; allowed: local | dask")
    n_tasks = count_tasks(cfg)
    if n_tasks > task_limit and not yes:
        raise ConfigError(f"the sweep has {n_tasks} tasks (> {task_limit}: objects x "
                          "strategies x mu x repetitions); pass --yes to run them all, or "
                          "shrink the config")
    check_output_location(out_dir)
    with folder_lock(out_dir), _stop_on_signals():
        return _run_locked(cfg, out_dir, executor=executor, workers=workers,
                           scheduler=scheduler, resume=resume, overwrite=overwrite,
                           progress=progress, command=command)


def _run_locked(cfg: ExperimentConfig, out_dir: Path, *, executor: str, workers: int,
                scheduler: str | None, resume: bool, overwrite: bool, progress: bool,
                command: list[str] | None) -> SweepResult:
    """run_sweep once the folder is locked and SIGINT / SIGTERM raise Interrupted."""
    import datetime
    ident = cfg.identity()
    plan = plan_folder(out_dir, ident, resume=resume, overwrite=overwrite)  # inspects only
    tasks = enumerate_tasks(cfg)
    done: dict[str, dict] = {}
    rerun: dict[str, str] = {}
    if resume:
        for tid, m in finished_markers(out_dir, tasks).items():
            if m.get("config") != ident:
                rerun[tid] = "its marker names another config"
            elif m.get("status") == "ok":  # failed tasks are retried
                why = task_file_problem(out_dir, tasks_by_id(tasks)[tid], m)
                if why:
                    rerun[tid] = why
                else:
                    done[tid] = m
    todo = [t for t in tasks if t.task_id not in done]
    bar = Progress(len(tasks), skipped=len(tasks) - len(todo), enabled=progress,
                   workers=workers)
    pool = _Executor(executor, min(workers, max(len(todo), 1)), scheduler)  # may raise
    markers = dict(done)
    previous: list[str] = []
    started = False
    try:
        # Validation and start-up succeeded: only now is anything removed or written.
        if plan.mode == "overwrite" and plan.remove:
            print(f"harness run: {plan.describe_removal()}", file=sys.stderr, flush=True)
        previous = (read_record(out_dir) or {}).get("files", []) if resume else []
        remove_planned(plan)  # overwrite: the previous sweep's files; resume: stale temp files
        (out_dir / TASKS_DIR).mkdir(parents=True, exist_ok=True)
        previous = [f for f in previous if (out_dir / f).exists()]
        write_record(out_dir, ident, "running", files=previous)
        started = True
        start = datetime.datetime.now(datetime.UTC)
        t0 = time.perf_counter()
        write_atomic(out_dir / "config.toml",
                     to_toml(cfg, header=f"resolved config of sweep {cfg.sweep.name!r} "
                                         f"(identity {ident})"))
        if done:
            bar.log(f"resuming: {len(done)} of {len(tasks)} tasks verified")
        for tid, why in rerun.items():
            bar.log(f"re-running {tid}: {why}")
        warned: set[str] = set()

        def on_done(task: Task, marker: dict) -> None:
            markers[task.task_id] = marker
            for cat, text in task_warnings(marker):
                if task.object_name not in text:
                    text = f"{task.object_name}: {text}"
                if text not in warned:  # once per sweep, whichever task(s) raised it
                    warned.add(text)
                    warnings.warn(text, cat, stacklevel=2)
            bar.update(marker)

        if todo:
            bar.log(f"{len(todo)} tasks on {executor} executor, {pool.workers} worker(s)"
                    + (f", scheduler {scheduler}" if scheduler and executor == "dask" else ""))
            pool.run(cfg, submission_order(todo), out_dir, on_done)
        pool.close()
        bad = merge_results(cfg, out_dir, tasks, markers)
    except KeyboardInterrupt as exc:  # SIGINT / SIGTERM (Interrupted) or a bare Ctrl-C
        for sig in (signal.SIGINT, signal.SIGTERM):  # the cleanup is not interrupted
            with contextlib.suppress(ValueError):
                signal.signal(sig, signal.SIG_IGN)
        signum = getattr(exc, "signum", signal.SIGINT)
        pool.terminate()
        if bar.tty and bar.enabled:
            bar.stream.write("\n")
        raise Interrupted(signum, _interrupted_line(cfg, out_dir, tasks, ident, previous,
                                                    signum, started, resume)) from None
    finally:
        if pool.pool is not None or pool.client is not None:  # failed: stop, do not wait
            pool.terminate()
    wall = time.perf_counter() - t0
    failed = sum(markers.get(t.task_id, {}).get("status") != "ok" or t.task_id in bad
                 for t in tasks)
    write_provenance(cfg, out_dir, start=start, command=command, executor=executor,
                     workers=workers, scheduler=scheduler, tasks=len(tasks), ran=len(todo),
                     skipped=len(tasks) - len(todo), rerun=len(rerun), failed=failed,
                     wall_s=wall)
    seal_folder(out_dir, ident)
    if failed:
        bar.log(f"{failed} task(s) failed: see {out_dir / 'task_errors.csv'}")
    return SweepResult(out_dir, len(tasks), len(todo), len(tasks) - len(todo), failed, wall,
                       rerun=len(rerun), removed=len(plan.remove))


def _interrupted_line(cfg, out_dir: Path, tasks: list[Task], ident: str,
                      previous: list[str], signum: int, started: bool, resume: bool) -> str:
    """Record the interruption in sweep.json; the one line saying what was kept."""
    name = signal.Signals(signum).name
    if not started:
        return f"interrupted ({name}) before the sweep started; nothing was written"
    kept = sum(m.get("status") == "ok" and m.get("config") == ident
               for m in finished_markers(out_dir, tasks).values())
    with contextlib.suppress(OutputError):
        write_record(out_dir, ident, "interrupted", files=previous,
                     extra={"interrupted_by": name, "tasks_kept": kept})
    again = "run the same command" if resume else "run the same command with --resume"
    return (f"interrupted ({name}): {kept} of {len(tasks)} tasks finished and kept in "
            f"{out_dir}; {again} to continue")


def check_output_location(out_dir: str | Path) -> None:
    """Results never land inside the installed package's source, nor in the source folders
    of the repository that holds it (a test or experiment pointing ``output`` at them)."""
    import harness
    target = Path(out_dir).expanduser().resolve()
    pkg = Path(harness.__file__).resolve().parent
    repo = pkg.parent
    places = [pkg]
    if (repo / "pyproject.toml").is_file():  # a source checkout (editable install)
        places += [repo / d for d in SOURCE_DIRS]
    for place in places:
        if target == place or place in target.parents:
            raise OutputFolderError(
                f"--output {out_dir}: inside the harness's source folder {place}; results "
                "go elsewhere (e.g. results/<name> or a folder outside the repository)")


# The merged tables whose digests sweep.json records, so `harness report` can tell an
# edited or truncated table from the one the merge wrote.
SEALED_TABLES = ("grasps.csv", "trials.csv", "summary.csv", "timings.csv", "task_errors.csv")


def seal_folder(out_dir: Path, identity: str) -> None:
    """Record every file now in ``out_dir`` as this sweep's, and the digests of its merged
    tables (call again after the report)."""
    out_dir = Path(out_dir)
    tables = {t: file_digest(out_dir / t) for t in SEALED_TABLES if (out_dir / t).is_file()}
    write_record(out_dir, identity, "done",
                 [f for f in folder_files(out_dir) if not f.startswith(TASKS_DIR + "/")],
                 extra={"tables": tables})


def tasks_by_id(tasks: list[Task]) -> dict[str, Task]:
    return {t.task_id: t for t in tasks}


def submission_order(tasks: list[Task]) -> list[Task]:
    """The first task of every object first, then the rest (config order).

    Each task decomposes its object (CoACD, cached on disk, one process per object at a
    time): starting one task per object first runs the decompositions of different
    objects in parallel on the workers. The merge is by task index, so the order tasks
    run in never changes the tables.
    """
    first = {}
    for t in tasks:
        first.setdefault(t.object, t)
    lead = list(first.values())
    ids = {t.index for t in lead}
    return lead + [t for t in tasks if t.index not in ids]


# ---------------------------------------------------------------------------------------
# merging
# ---------------------------------------------------------------------------------------
def _read_csv(path: Path):
    import pandas as pd
    return pd.read_csv(path)


def _read_task(out_dir: Path, task: Task, marker: dict):
    """(grasps, trials) of an ok task, or a str saying why its files cannot be merged."""
    why = task_file_problem(out_dir, task, marker)
    if why:
        return f"task files do not match the marker: {why} (run again with --resume)"
    p = task_paths(out_dir, task)
    try:
        return _read_csv(p["grasps"]), _read_csv(p["trials"])
    except Exception as exc:  # EmptyDataError, ParserError, OSError: report, never crash
        return f"unreadable task file ({type(exc).__name__}: {exc}); run again with --resume"


def merge_results(cfg: ExperimentConfig, out_dir: Path, tasks: list[Task],
                  markers: dict[str, dict]) -> set[str]:
    """grasps.csv, trials.csv, summary.csv, timings.csv and task_errors.csv, in task order.

    Returns the ids of ok tasks whose files could not be merged (reported in
    task_errors.csv, counted as failed); a bad task file never stops the merge.
    """
    import pandas as pd

    grasp_parts, trial_parts, timing_rows, error_rows = [], [], [], []
    bad: set[str] = set()
    for t in tasks:
        m = markers.get(t.task_id, {"status": "missing", "error": "task did not run"})
        base = {"task_id": t.task_id, "object": t.object_name, "strategy": t.strategy,
                "mu": t.mu, "repetition": t.repetition}
        got = _read_task(out_dir, t, m) if m.get("status") == "ok" else None
        if isinstance(got, str):
            bad.add(t.task_id)
            m = m | {"status": "error", "error": got}
        if got is not None and not isinstance(got, str):
            g, tr = got
            if len(g):
                grasp_parts.append(g)
            if len(tr):
                trial_parts.append(tr)
        else:
            error_rows.append(base | {"error": m.get("error", "missing task files"),
                                      "traceback": m.get("traceback", "")})
        row = base | {k: m.get(k) for k in (
            "status", "grasps", "candidates", "prefilter_passed", "found", "found_total",
            "stopped_by",
            "plan_s", "score_s", "shake_s", "total_s", "pid")}
        row["decomposition_warnings"] = "; ".join(m.get("decomposition_warnings") or ())
        timing_rows.append(row)
    grasps = pd.concat(grasp_parts, ignore_index=True) if grasp_parts else \
        pd.DataFrame(columns=TASK_COLUMNS + ["grasp_id"])
    trials = pd.concat(trial_parts, ignore_index=True) if trial_parts else \
        pd.DataFrame(columns=TASK_COLUMNS + ["grasp_id", "disturbance_id"])
    timings = pd.DataFrame(timing_rows)
    write_csv_atomic(grasps, out_dir / "grasps.csv")
    write_csv_atomic(trials, out_dir / "trials.csv")
    write_csv_atomic(timings, out_dir / "timings.csv")
    write_csv_atomic(pd.DataFrame(error_rows, columns=TASK_COLUMNS + ["error", "traceback"]),
                     out_dir / "task_errors.csv")
    write_csv_atomic(summarize(cfg, tasks, grasps, timings), out_dir / "summary.csv")
    return bad


def summarize(cfg: ExperimentConfig, tasks: list[Task], grasps, timings):
    """One row per object × strategy × mu (config order); deterministic columns only."""
    import pandas as pd

    from harness.experiment.stats import cluster_bootstrap_ci
    rows = []
    groups = dict.fromkeys((t.object_name, t.strategy, t.mu) for t in tasks)
    # The epsilon columns of the metrics this config scores ([metrics] metrics; eps_l1
    # always), or that the tables hold: metrics = ["l1", "volume"] has no eps_linf, and
    # the summary raised KeyError 'eps_linf' after every task had run.
    eps_cols = [c for c in ("eps_l1", "eps_linf")
                if c == "eps_l1" or c in grasps or cfg.score.wants(c.removeprefix("eps_"))]
    for obj, strat, mu in groups:
        sel = (grasps["object"] == obj) & (grasps["strategy"] == strat) & (grasps["mu"] == mu)
        g = grasps[sel] if len(grasps) else grasps
        tsel = (timings["object"] == obj) & (timings["strategy"] == strat) & \
            (timings["mu"] == mu)
        tm = timings[tsel]
        n = len(g)
        row = {"object": obj, "strategy": strat, "mu": mu, "tasks": int(len(tm)),
               "tasks_failed": int((tm["status"] != "ok").sum()),
               "tasks_time_capped": int((tm["stopped_by"] == STOP_TIME).sum()),
               "candidates": int(pd.to_numeric(tm["candidates"], errors="coerce")
                                 .fillna(0).sum()),
               "found": int(pd.to_numeric(tm["found"], errors="coerce").fillna(0).sum()),
               "grasps": n}
        fc = g["force_closure"].astype(bool).to_numpy() if n else np.zeros(0, bool)
        row["fc_ratio"] = float(fc.mean()) if n else np.nan
        for col in eps_cols:
            v = g[col].to_numpy(float) if n and col in g else np.full(n, np.nan)
            row[f"{col}_mean"] = float(v.mean()) if n else np.nan
            row[f"{col}_median"] = float(np.median(v)) if n else np.nan
        if n and "eps_l1_exact" in g:
            v = g["eps_l1_exact"].to_numpy(float)
            row["eps_l1_exact_median"] = float(np.nanmedian(v)) if np.isfinite(v).any() \
                else np.nan
        n_tr = g["trials"].to_numpy(float) if n else np.zeros(0)
        n_dist = g["trials_disturbed"].to_numpy(float) if n else np.zeros(0)
        n_held = g["trials_held"].to_numpy(float) if n else np.zeros(0)
        settled = g["settled"].astype(bool).to_numpy() if n else np.zeros(0, bool)
        shaken = n_tr > 0
        row["grasps_shaken"] = int(shaken.sum())
        row["grasps_settled"] = int((settled & shaken).sum())
        row["trials"] = int(n_tr.sum())
        row["trials_disturbed"] = int(n_dist.sum())
        # end to end: a grasp that never settled counts as not held ...
        row["hold_rate"] = float(n_held.sum() / n_tr.sum()) if n_tr.sum() else np.nan
        rng = np.random.default_rng(np.random.SeedSequence(
            cfg.sweep.seed, spawn_key=stable_key(f"summary|{obj}|{strat}|{mu!r}")))
        lo, hi = cluster_bootstrap_ci(n_held, n_tr, rng, BOOTSTRAP_SAMPLES)
        row["hold_rate_ci_low"], row["hold_rate_ci_high"] = lo, hi
        # ... and conditional on the grasp having settled (never-disturbed grasps left out)
        row["hold_rate_settled"] = float(n_held.sum() / n_dist.sum()) if n_dist.sum() \
            else np.nan
        lo, hi = cluster_bootstrap_ci(n_held, n_dist, rng, BOOTSTRAP_SAMPLES)
        row["hold_rate_settled_ci_low"], row["hold_rate_settled_ci_high"] = lo, hi
        held_all = g["held_all"].astype(bool).to_numpy() if n else np.zeros(0, bool)
        row["held_all_ratio"] = float(held_all[shaken].mean()) if shaken.any() else np.nan
        row["held_all_ratio_settled"] = float(held_all[settled].mean()) if settled.any() \
            else np.nan
        rows.append(row)
    return pd.DataFrame(rows)


def write_provenance(cfg: ExperimentConfig, out_dir: Path, *, start, command, **info) -> None:
    import datetime
    import platform
    from importlib import metadata
    versions = {}
    for pkg in PACKAGES:
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    prov = {"sweep": cfg.sweep.name, "seed": cfg.sweep.seed, "config_identity": cfg.identity(),
            "command": command if command is not None else sys.argv,
            "cwd": os.getcwd(), "start": start.isoformat(),
            "end": datetime.datetime.now(datetime.UTC).isoformat(),
            "git_commit": _git_commit(), "host": platform.node(),
            "platform": platform.platform(), "python": platform.python_version(),
            "host_cores": os.cpu_count(), "usable_cores": default_workers(),
            "packages": versions} | info
    write_json_atomic(prov, out_dir / "provenance.json")


def _git_commit() -> str | None:
    import subprocess
    try:
        r = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                           timeout=5, cwd=Path(__file__).resolve().parent)
        return r.stdout.strip() or None if r.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None
