"""Shared fixtures: seeded randomness and an isolated on-disk cache per test run."""

from __future__ import annotations

import os

import numpy as np
import pytest

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    # headless, as the harness command does (harness.cli.app.main): the offscreen renderer
    # through EGL; set before any test imports mujoco, which reads it once
    os.environ["MUJOCO_GL"] = "egl"


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


@pytest.fixture(scope="session", autouse=True)
def _isolated_cache(tmp_path_factory):
    """Decomposition and medial-axis caches go to a temporary folder, never ~/.cache.

    Under pytest-xdist the workers of one run share it (the base temp folder's parent is
    the run's): every cache file is written to a temporary name and renamed, so two
    workers computing the same CoACD parts leave one valid file, and the second worker
    reads what the first computed instead of computing it again.
    """
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = tmp_path_factory.getbasetemp().parent / "harness-cache"
        root.mkdir(exist_ok=True)
    else:
        root = tmp_path_factory.mktemp("harness-cache")
    mp = pytest.MonkeyPatch()
    mp.setenv("HARNESS_CACHE_DIR", str(root))
    yield
    mp.undo()
