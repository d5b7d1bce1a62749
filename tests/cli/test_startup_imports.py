"""Start-up: a command imports only what it uses. Each case runs the command in a fresh
interpreter and reads sys.modules after it (benchmarks/startup.py times the same commands;
docs/metrics.md, "Start-up"). No timing here.

Not asserted, because the command uses them: numpy for a command's --help whose stage
config module needs it; trimesh and pandas for ``harness score`` and ``harness plan`` runs
(load_object builds and repairs the mesh with trimesh; harness.experiment.pipeline reads
and writes the grasp table with pandas).
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from harness.cli.app import SUBCOMMANDS

HEAVY = ("numpy", "scipy", "pandas", "trimesh", "mujoco", "coacd", "matplotlib", "dask",
         "distributed")
# what the simulation, CoACD, the report and the Dask executor need, and nothing a
# command's parser or the analytic stages need
NEVER_AT_PARSE = ("scipy", "pandas", "trimesh", "mujoco", "coacd", "matplotlib", "dask",
                  "distributed")
CODE = f"""
import json, sys
from harness.cli.app import main
try:
    rc = main(sys.argv[1:])
except SystemExit as exc:
    rc = exc.code
heavy = sorted(m for m in {HEAVY!r} if m in sys.modules)
print("\\n" + json.dumps({{"rc": rc, "heavy": heavy}}))
"""


def imported(*args: str, cwd=None) -> set[str]:
    """The heavy packages in sys.modules after ``harness ARGS`` (which must exit 0)."""
    res = subprocess.run([sys.executable, "-c", CODE, *args], capture_output=True,
                         text=True, cwd=cwd, timeout=300)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["rc"] in (0, None), (args, out, res.stderr)
    return set(out["heavy"])


def test_top_level_help_imports_nothing_heavy():
    assert imported("--help") == set()


@pytest.mark.parametrize("command", SUBCOMMANDS)
def test_a_commands_help_imports_no_simulation_decomposition_mesh_or_table_library(command):
    assert not imported(command, "--help") & set(NEVER_AT_PARSE)


@pytest.fixture(scope="module")
def box_grasps(tmp_path_factory):
    """A small box plan (collision surface: the box is convex, so no CoACD) -> its CSV,
    and the heavy packages the plan imported."""
    out = tmp_path_factory.mktemp("startup") / "g.csv"
    heavy = imported("plan", "--object", "box", "--samples", "200", "--max-iterations", "4",
                     "--max-grasps", "10", "--out", str(out))
    return out, heavy


def test_plan_imports_no_simulation_decomposition_or_plotting(box_grasps):
    _, heavy = box_grasps
    assert not heavy & {"mujoco", "coacd", "matplotlib", "dask", "distributed"}


def test_score_imports_no_simulation_decomposition_or_plotting(box_grasps, tmp_path):
    grasps, _ = box_grasps
    heavy = imported("score", "--object", "box", "--grasps", str(grasps), "--out",
                     str(tmp_path / "s.csv"))
    assert not heavy & {"mujoco", "coacd", "matplotlib", "dask", "distributed"}
    assert (tmp_path / "s.csv").read_text().count("\n") == 11  # header + 10 grasps
