"""Seed streams: every random choice comes from a Generator derived from the experiment
seed and a stable hash of the thing it is for (docs/formats.md, "Seeds"), never from
Python's ``hash()`` (salted per process) or global state.
"""

from __future__ import annotations

import hashlib
from typing import Any

# A task's child streams, in their fixed order: child i depends only on i, so adding a
# stream never changes the others (harness.experiment.pipeline wires them to the stages;
# the report rebuilds a grasp's shake seed from grasps.csv with them).
STREAMS = ("sample", "plan", "shake", "keep", "score")


def stable_key(text: str) -> tuple[int, ...]:
    """Four 32-bit words of sha256(text): the same in every process and Python version."""
    d = hashlib.sha256(text.encode()).digest()
    return tuple(int.from_bytes(d[i:i + 4], "little") for i in range(0, 16, 4))


def seed_key_text(ss) -> str:
    """A SeedSequence's spawn key as grasps.csv's ``seed_key`` writes it (dot-separated)."""
    return ".".join(str(int(k)) for k in ss.spawn_key)


def seed_streams(seed: int, seed_key: str | tuple[int, ...]) -> dict[str, Any]:
    """The task's child streams {name: SeedSequence} from grasps.csv's seed columns."""
    import numpy as np
    key = tuple(int(k) for k in seed_key.split(".")) if isinstance(seed_key, str) \
        else tuple(seed_key)
    root = np.random.SeedSequence(int(seed), spawn_key=key)
    return dict(zip(STREAMS, root.spawn(len(STREAMS)), strict=True))


def stream_seed(ss) -> int:
    """An integer seed (for configs that take one) drawn from a stream."""
    import numpy as np
    return int(ss.generate_state(1, dtype=np.uint64)[0] % (2**63))
