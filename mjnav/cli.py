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

from mjnav.errors import MjnavError

COMMANDS = ("bench", "train", "render", "perf", "episodes")
"""Subcommands, one module each under ``mjnav/commands/``, in ``--help`` order."""


def main(argv=None) -> int:
    """Entry point of the ``mjnav`` console script."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    # The commands are imported only now: importing mujoco and dm_control reads
    # MUJOCO_GL once, so it must be set first (``import mjnav`` loads neither).
    modules = {name: importlib.import_module(f"mjnav.commands.{name}") for name in COMMANDS}
    parser = argparse.ArgumentParser(prog="mjnav", description="MuJoCo navigation benchmark")
    sub = parser.add_subparsers(dest="command", required=True)
    for module in modules.values():
        module.add_parser(sub)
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
