"""The package surface: flat API, light import, CLI help lists every sub-command."""

from __future__ import annotations

import subprocess
import sys

import harness
from harness.cli.app import SUBCOMMANDS, build_parser


def test_every_export_resolves():
    for name in harness.__all__:
        assert getattr(harness, name) is not None


def test_import_and_help_stay_light():
    code = ("import sys, harness, harness.cli.app; harness.cli.app.build_parser(); "
            "heavy = [m for m in ('mujoco', 'trimesh', 'coacd', 'pandas', 'matplotlib', "
            "'dask', 'scipy') if m in sys.modules]; print(','.join(heavy))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "", f"import harness pulled in heavy modules: {out}"


def test_help_lists_all_subcommands():
    text = build_parser().format_help()
    for name in SUBCOMMANDS:
        assert name in text
    out = subprocess.run([sys.executable, "-m", "harness.cli", "--help"], capture_output=True,
                         text=True, check=True).stdout
    assert "objects" in out and "run" in out


def test_objects_command_lists_builtins(capsys):
    from harness.cli import main
    assert main(["objects"]) == 0
    out = capsys.readouterr().out
    for name in harness.BUILTINS:
        assert name in out


def test_ruff_is_clean():
    """The style check of pyproject.toml's [tool.ruff] holds for the whole tree."""
    import shutil
    from pathlib import Path
    exe = shutil.which("ruff") or str(Path(sys.executable).with_name("ruff"))
    root = Path(__file__).resolve().parents[1]
    res = subprocess.run([exe, "check", "--no-cache", str(root)], capture_output=True,
                         text=True, cwd=root)
    assert res.returncode == 0, res.stdout + res.stderr


def test_readme_lists_every_cli_flag():
    """Every flag of every sub-command appears in the README's command-line section, but
    the flags `harness shake` generates from the protocol's config fields (destination
    ``owner__field``): the README names them as ``--KEY``, and docs/protocol.md's parameter
    table has every field (tests/sim/test_protocol_doc.py)."""
    import argparse
    from pathlib import Path
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = readme.split("## Command line", 1)[1].split("\n## ", 1)[0]
    sub = next(a for a in build_parser()._actions
               if isinstance(a, argparse._SubParsersAction))
    missing = []
    for name in SUBCOMMANDS:
        assert f"harness {name}" in section, name
        for action in sub.choices[name]._actions:
            if "__" in action.dest:
                assert "[--KEY ...]" in section, "the generated flags' line"
                continue
            for opt in action.option_strings:
                if opt.startswith("--") and opt != "--help" and opt not in section:
                    missing.append(f"{name} {opt}")
    assert not missing, f"README's command line misses: {', '.join(missing)}"
