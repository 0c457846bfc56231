"""The ``mjnav`` command line.

Each subcommand lives in its own module under ``mjnav/commands/`` exposing
``add_parser(subparsers)`` and ``run(args) -> int``. The CLI sets rendering
defaults (``MUJOCO_GL=egl`` unless the user set it) before anything imports
mujoco, and turns every ``MjnavError`` into one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

COMMANDS = ("perf", "bench", "train", "render")


def _available_commands():
    found = []
    for name in COMMANDS:
        try:
            found.append((name, importlib.import_module(f"mjnav.commands.{name}")))
        except ModuleNotFoundError as e:
            if e.name != f"mjnav.commands.{name}":
                raise
    return found


def main(argv=None) -> int:
    """Entry point of the ``mjnav`` console script."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from mjnav.errors import MjnavError

    parser = argparse.ArgumentParser(prog="mjnav", description="MuJoCo navigation benchmark")
    sub = parser.add_subparsers(dest="command", required=True)
    modules = {}
    for name, module in _available_commands():
        module.add_parser(sub)
        modules[name] = module
    args = parser.parse_args(argv)
    try:
        return int(modules[args.command].run(args) or 0)
    except MjnavError as e:
        # One line, always: a wrapped library message may span several.
        message = " ".join(str(e).split())
        print(f"mjnav {args.command}: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"mjnav {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
