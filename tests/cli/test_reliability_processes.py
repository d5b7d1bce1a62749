"""Processes of a sweep through the CLI: a killed main process, two signals, CoACD, ports.

* ``kill -9`` of a sweep's main process (it cannot clean up) takes every process of the
  sweep with it within seconds, and no task file is written after it died (a worker that
  went on would leave files that --resume takes for finished tasks).
* Two signals in a row give one line and the code of the signal handled first, never a
  traceback; SIGINT / SIGTERM during CoACD stop the command at once, not when CoACD
  returns; running CoACD that way leaves its parts unchanged.
* A Dask LocalCluster binds no fixed port (the scheduler's HTTP server took 8787, and a
  second cluster on the machine printed "Port 8787 is already in use").

Deadlines are generous and only bound a poll: the fast path is measured, not asserted.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

pytestmark = pytest.mark.slow  # real sweeps and CoACD runs, seconds each

CONFIG = """
[sweep]
name = "procs"
seed = 7
output = "{out}"
repetitions = {reps}
[objects]
names = ["{obj}"]
[planner]
strategies = ["uniform", "random4sp"]
samples = 200
max_iterations = 100
iterations = {{uniform = 3}}
max_grasps = 3
time_limit_s = 60.0
[friction]
mu = [0.5]
[simulation]
window_s = 0.1
[disturbances]
magnitudes = [0.5]
{extra}"""
# CoACD settings that make the torus's decomposition take many minutes (its default takes
# ~2 s): a command stopped within the poll's deadline was not waiting for it.
SLOW_COACD = """[decomposition]
threshold = 0.01
mcts_iterations = 2000
mcts_nodes = 40
mcts_max_depth = 7
max_input_faces = 0
"""
TASK_FILE_SUFFIXES = (".json", ".grasps.csv", ".trials.csv")


def _config(d: Path, reps: int, obj: str = "box", extra: str = "") -> Path:
    p = d / f"procs-{obj}-{reps}.toml"
    p.write_text(CONFIG.format(out=d / "results", reps=reps, obj=obj, extra=extra))
    return p


def _start(argv: list[str], log: Path, cache: Path) -> subprocess.Popen:
    env = dict(os.environ, HARNESS_CACHE_DIR=str(cache))
    with open(log, "wb") as fh:  # a file, not a pipe: no process blocks on a full pipe
        return subprocess.Popen([sys.executable, "-m", "harness.cli", *argv], stdout=fh,
                                stderr=subprocess.STDOUT, start_new_session=True, env=env)


def _run_argv(cfg: Path, out: Path, *extra: str) -> list[str]:
    return ["run", str(cfg), "--output", str(out), "--no-report", "--quiet", *extra]


def _poll(cond, timeout: float, what: str, proc: subprocess.Popen | None = None) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert proc is None or proc.poll() is None, f"the command ended before {what}"
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


def _live(procs: list[psutil.Process]) -> list[str]:
    """The processes of ``procs`` still running (a zombie has exited: in a container whose
    PID 1 does not reap orphans, killed workers stay zombies)."""
    out = []
    for p in procs:
        with contextlib.suppress(psutil.Error):
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                out.append(f"{p.pid} {' '.join(p.cmdline())[:120]}")
    return out


def _group(pgid: int) -> list[psutil.Process]:
    out = []
    for p in psutil.process_iter():
        with contextlib.suppress(psutil.Error):
            if os.getpgid(p.pid) == pgid:
                out.append(p)
    return out


def _stop_all(proc: subprocess.Popen, procs: list[psutil.Process]) -> None:
    """SIGKILL whatever a test left: its command's process group and the processes it
    recorded (a test that failed must not leave workers running)."""
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)
    for p in procs:
        with contextlib.suppress(psutil.Error):
            p.kill()
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=30)


def _task_files(out: Path) -> set[str]:
    tasks = out / "tasks"
    if not tasks.is_dir():
        return set()
    return {p.name for p in tasks.iterdir()
            if p.name.endswith(TASK_FILE_SUFFIXES) and not p.name.startswith(".")}


def _lines(log: Path) -> list[str]:
    return [ln for ln in log.read_text().splitlines() if ln.strip()]


@pytest.mark.parametrize("executor", ["local", "dask"])
def test_kill_9_of_the_main_process_ends_every_worker_and_no_task_file_follows(
        tmp_path, executor):
    """The main's descendants, recorded while tasks run, are gone soon after its SIGKILL
    (polled up to 60 s; measured well under a second), and the task files are those of
    the moment it died. With the process pool, the workers' parent is the forkserver,
    which the workers keep alive: they used to run on for minutes and write task files."""
    out = tmp_path / "out"
    proc = _start(_run_argv(_config(tmp_path, reps=40), out, "--workers", "2",
                            "--executor", executor), tmp_path / "log", tmp_path / "cache")
    procs: list[psutil.Process] = []
    try:
        _poll(lambda: _task_files(out), 180, "a finished task", proc)
        procs = psutil.Process(proc.pid).children(recursive=True)
        _poll(lambda: len(_live(psutil.Process(proc.pid).children(recursive=True))) >= 2,
              60, "two workers", proc)
        procs = psutil.Process(proc.pid).children(recursive=True)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        at_death = _task_files(out)
        _poll(lambda: not _live(procs) and not _live(_group(proc.pid)), 60,
              f"the sweep's processes to end: {_live(procs) + _live(_group(proc.pid))}")
        assert _task_files(out) == at_death, "a task file was written after the main died"
    finally:
        _stop_all(proc, procs)
    assert len(procs) >= 2, procs


@pytest.mark.parametrize("executor", ["local", "dask"])
def test_sigterm_and_sigint_in_a_row_give_one_line_and_no_traceback(tmp_path, executor):
    """SIGTERM then SIGINT at once (both arrive before the process handles either, so
    they run in signal-number order: SIGINT first). The second one used to find the
    handler replaced by SIG_IGN: "OSError: Signal 15 ignored due to race condition" with
    a traceback. Either code is the contract's, as long as the line names the same."""
    out = tmp_path / "out"
    log = tmp_path / "log"
    proc = _start(_run_argv(_config(tmp_path, reps=40), out, "--workers", "2",
                            "--executor", executor), log, tmp_path / "cache")
    procs: list[psutil.Process] = []
    try:
        _poll(lambda: _task_files(out), 180, "a finished task", proc)
        procs = psutil.Process(proc.pid).children(recursive=True)
        os.kill(proc.pid, signal.SIGTERM)
        os.kill(proc.pid, signal.SIGINT)
        rc = proc.wait(timeout=60)
        _poll(lambda: not _live(procs) and not _live(_group(proc.pid)), 60,
              "the sweep's processes to end")
    finally:
        _stop_all(proc, procs)
    text = log.read_text()
    assert "Traceback" not in text and "race condition" not in text, text
    assert rc in (130, 143), (rc, text)
    lines = _lines(log)
    assert len(lines) == 1, text
    name = signal.Signals(rc - 128).name
    assert lines[0].startswith(f"harness run: interrupted ({name}): "), lines[0]


def _wait_for_coacd(proc: subprocess.Popen, log: Path) -> None:
    """Until the command has printed that CoACD starts, and a second more (a signal sent
    before CoACD's call only makes the test weaker, never failing)."""
    _poll(lambda: "CoACD: decomposing" in log.read_text(), 180, "CoACD to start", proc)
    time.sleep(1.0)


@pytest.mark.parametrize("sigs", [("SIGINT",), ("SIGTERM",), ("SIGTERM", "SIGINT")],
                         ids=["sigint", "sigterm", "sigterm-then-sigint"])
def test_a_signal_during_coacd_stops_the_command_at_once(tmp_path, sigs):
    """A 1-worker sweep (CoACD in the main process's main thread) on a decomposition that
    takes many minutes: the signal ends it with one line long before CoACD could return
    (it used to be handled only then). With two signals, the second is sent once the
    first's line is out, while the command is ending: still that line, its code."""
    out = tmp_path / "out"
    log = tmp_path / "log"
    cfg = _config(tmp_path, reps=1, obj="torus", extra=SLOW_COACD)
    proc = _start(_run_argv(cfg, out, "--workers", "1"), log, tmp_path / "cache")
    try:
        _wait_for_coacd(proc, log)
        os.kill(proc.pid, getattr(signal, sigs[0]))
        if len(sigs) > 1:
            _poll(lambda: "interrupted" in log.read_text() or proc.poll() is not None, 60,
                  "the first signal's line")
            with contextlib.suppress(ProcessLookupError):
                os.kill(proc.pid, getattr(signal, sigs[1]))
        rc = proc.wait(timeout=60)
    finally:
        _stop_all(proc, [])
    text = log.read_text()
    assert "Traceback" not in text, text
    assert rc == 128 + getattr(signal, sigs[0]), (rc, text)
    lines = [ln for ln in _lines(log) if not ln.startswith("CoACD: ")]
    assert len(lines) == 1, text
    assert lines[0].startswith(f"harness run: interrupted ({sigs[0]}): 0 of 2 tasks"), text


def test_coacd_run_interruptibly_gives_the_same_parts(tmp_path):
    """The parts of decomposition._run_coacd (CoACD in a thread, the main thread waiting)
    equal those of a direct coacd.run_coacd call on the same input, array for array."""
    code = """
import numpy as np, coacd
from dataclasses import asdict
from harness.geometry import decomposition as d
from harness.geometry.loading import load_object
p = d.CoacdParams()
v, f = d._coacd_input(load_object("l_shape").mesh, p)
ours = d._run_coacd(v, f, p)
kw = asdict(p); kw.pop("max_input_faces")
coacd.set_log_level("error")
ref = coacd.run_coacd(coacd.Mesh(np.ascontiguousarray(v, dtype=np.double),
                                 np.ascontiguousarray(f, dtype=np.int32)), **kw)
assert len(ours) == len(ref) > 1, (len(ours), len(ref))
for (v1, f1), (v2, f2) in zip(ours, ref):
    assert np.array_equal(v1, v2) and np.array_equal(f1, f2)
print("same", len(ours))
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300, cwd=tmp_path)
    assert r.returncode == 0 and r.stdout.startswith("same"), r.stdout + r.stderr


def test_two_dask_sweeps_at_once_bind_no_common_port(tmp_path):
    """A Dask sweep run while another one holds its LocalCluster: neither prints "already
    in use". The scheduler always starts an HTTP server, and at 8787 unless told
    otherwise (dashboard_address=None only leaves the dashboard's pages out), so the
    second cluster on the machine found the port taken and said so on stderr. Two of our
    own sweeps at once collide whether or not anything else holds 8787, so the test
    depends on no port being free or taken: with every port OS-chosen, neither warns."""
    first_out, second_out = tmp_path / "first", tmp_path / "second"
    first_log, second_log = tmp_path / "first.log", tmp_path / "second.log"
    first = _start(_run_argv(_config(tmp_path, reps=40), first_out, "--workers", "1",
                             "--executor", "dask"), first_log, tmp_path / "cache")
    second = None
    try:
        _poll(lambda: _task_files(first_out), 180, "the first sweep's first task", first)
        second = _start(_run_argv(_config(tmp_path, reps=1), second_out, "--workers", "1",
                                  "--executor", "dask"), second_log, tmp_path / "cache")
        rc = second.wait(timeout=300)
        assert first.poll() is None, "the first sweep ended before the second did"
        os.kill(first.pid, signal.SIGTERM)
        first_rc = first.wait(timeout=60)
    finally:
        for p in (first, second):
            if p is not None:
                _stop_all(p, [])
    second_text, first_text = second_log.read_text(), first_log.read_text()
    assert rc == 0 and "already in use" not in second_text, second_text
    assert first_rc == 143 and "already in use" not in first_text, first_text
    assert len(_lines(first_log)) == 1, first_text
