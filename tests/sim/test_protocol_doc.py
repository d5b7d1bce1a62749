"""docs/protocol.md's parameter table names every field of the simulation protocol's
configs (ShakeConfig, SceneConfig and its HandConfig) and nothing else, so a new or renamed
parameter cannot go undocumented (each row gives the default and the reason for it)."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

from harness.sim.hand import HandConfig
from harness.sim.protocol import ShakeConfig
from harness.sim.scene import SceneConfig

DOC = Path(__file__).resolve().parents[2] / "docs" / "protocol.md"


def _table_names() -> list[str]:
    text = DOC.read_text()
    table = text.split("## Parameters", 1)[1]
    names = []
    for line in table.splitlines():
        if not line.startswith("| `"):
            if names and not line.startswith("|"):
                break
            continue
        first = line.split("|")[1]
        names += re.findall(r"`([a-z_0-9]+)`", first)
    return names


def test_parameter_table_matches_the_configs():
    fields = ({f.name for c in (SceneConfig, HandConfig) for f in dataclasses.fields(c)}
              - {"hand"}) | set(ShakeConfig().keys()) | {"seed"}  # (hand: the HandConfig)
    names = _table_names()
    assert len(names) == len(set(names)), "a parameter has two rows"
    rows = set(names)
    assert not fields - rows, f"undocumented in docs/protocol.md: {sorted(fields - rows)}"
    assert not rows - fields, f"rows for parameters that do not exist: {sorted(rows - fields)}"


def test_the_profiles_line_names_every_registered_profile():
    """The registry is the list: docs/protocol.md's "Profiles" names its members in its
    order (a profile added to harness.sim.profiles needs its doc)."""
    from harness.sim.profiles import PROFILES
    line = next(ln for ln in DOC.read_text().splitlines() if ln.startswith("* **Profiles**"))
    assert f"`{' | '.join(PROFILES)}`" in line, (line, list(PROFILES))


def section_classes(section: str) -> list[type]:
    """The configs whose declared fields are a TOML section's keys, in config.toml's order
    of their fields (the scene and its hand, then the protocol's parts)."""
    from harness.geometry.decomposition import CoacdParams
    from harness.sim.protocol import PARTS
    if section == "decomposition":
        return [CoacdParams]
    scene = [SceneConfig, HandConfig] if section == "simulation" else []
    return scene + [cls for _, cls in PARTS if cls.SECTION == section]


def test_the_reference_tables_are_the_declarations():
    """docs/protocol.md's "Parameter reference" tables are harness.core.params'
    markdown_table of each section's configs: default, unit, allowed values and help come
    from the one declaration of each field (the TOML checks, the flags and --help read the
    same one). To refresh after a change: print(markdown_table(section_classes(s)))."""
    from harness.core.testing import assert_table_is_declared
    for section in ("simulation", "disturbances", "decomposition"):
        assert_table_is_declared(DOC, section, section_classes(section))
