"""`harness ...` command line. Each sub-command lives in harness/cli/<name>.py with
``register(subparsers)`` (argparse only, no heavy imports) and ``run(args) -> int``.

Exit codes: 0 success, 2 bad input (a HarnessError: the message says what to fix).
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Order = order in --help.
SUBCOMMANDS = ("evaluate", "objects", "score", "plan", "shake", "scene", "run", "report",
               "common")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="harness",
        description="Validate analytic four-fingertip grasps in MuJoCo: plan, score "
                    "(force closure, Ferrari-Canny epsilon), shake, sweep and report.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in SUBCOMMANDS:
        importlib.import_module(f"harness.cli.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    import warnings

    from harness.core.errors import ConfigError, HarnessError, HarnessWarning
    parser = build_parser()
    args = parser.parse_args(argv)

    shown: set[str] = set()

    def show(message, category, filename, lineno, file=None, line=None):
        # The harness's own warnings (mesh repaired, CoACD volume off, ...) as one line
        # each, each text once per command: an object is loaded by the config check and
        # by every task, and a sweep of 2 tasks printed the same repair 5 times.
        # Anything else keeps Python's format.
        if issubclass(category, HarnessWarning):
            text = f"harness {args.command}: warning: {message}"
            if text not in shown:
                shown.add(text)
                print(text, file=sys.stderr)
        else:
            default_show(message, category, filename, lineno, file, line)

    default_show = warnings.showwarning
    warnings.showwarning = show
    try:
        seed = getattr(args, "seed", None)
        if seed is not None and not 0 <= seed < 2**63:
            raise ConfigError(f"--seed {seed}: a seed is an integer 0 <= seed < 2**63")
        return int(args.handler(args) or 0)
    except HarnessError as exc:
        # One line: some messages quote a library's multi-line text (MuJoCo's compiler).
        text = " ".join(line.strip() for line in str(exc).splitlines() if line.strip())
        print(f"harness {args.command}: error: {text}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        hint = ("; finished tasks are kept: run the same command with --resume to "
                "continue" if args.command == "run" and not getattr(args, "resume", False)
                else "; finished tasks are kept: run it again to continue"
                if args.command == "run" else "")
        print(f"harness {args.command}: interrupted{hint}", file=sys.stderr)
        return 130
    finally:
        warnings.showwarning = default_show


