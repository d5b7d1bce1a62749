"""`harness ...` command line. Each sub-command lives in harness/commands/<name>.py with
``register(subparsers)`` (argparse only, no heavy imports) and ``run(args) -> int``.

Exit codes: 0 success, 2 bad input (a HarnessError: the message says what to fix).
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Order = order in --help.
SUBCOMMANDS = ("objects", "score", "plan", "shake", "scene", "run", "report")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="harness",
        description="Validate analytic four-fingertip grasps in MuJoCo: plan, score "
                    "(force closure, Ferrari-Canny epsilon), shake, sweep and report.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in SUBCOMMANDS:
        try:
            mod = importlib.import_module(f"harness.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"harness.commands.{name}":
                raise
            continue  # sub-command not built yet
        mod.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from harness.errors import HarnessError
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except HarnessError as exc:
        print(f"harness {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"harness {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
