"""Subcommands of the mjnav CLI, one module each, named in :data:`mjnav.cli.COMMANDS`.

Command ``<name>`` is ``<name>.py`` with ``add_parser(subparsers)`` and ``run(args) -> int``,
importing only light modules at its top (``--help`` loads no torch, mujoco or matplotlib);
``run`` imports the work from ``<name>_impl.py`` (an entry in tests/test_layers.py's
LOCAL_IMPORTS_ALLOWED). Append ``<name>`` to COMMANDS; tests/test_cli_startup.py checks it.
"""
