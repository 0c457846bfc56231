"""What ``mjnav report`` does once its arguments are parsed (:func:`run`): the heavy half
of :mod:`mjnav.commands.report`, which imports this module only when the command runs."""

from __future__ import annotations

import json
import sys

from mjnav.errors import MjnavError
from mjnav.eval import report_blocks
from mjnav.eval.report_args import check_table, parse_groups
from mjnav.eval.report_markdown import report
from mjnav.io import check_output_path, write_bytes_atomic


def _markdown_mode(args) -> int:
    """``--update MD...`` or ``--check MD...``: every marker holds its own files and options."""
    given = [flag for flag, value in (("FILES", args.files), ("--table", args.table != "tiers" or None),
                                      ("--group", args.group), ("--upto", args.upto), ("--plot", args.plot), ("--json", args.json))
             if value]
    if args.update and args.check:
        raise MjnavError("give --update or --check, not both")
    if given:
        raise MjnavError(f"{', '.join(given)} do not go with --update/--check: each section's marker holds "
                         "its own files and options")
    if args.update:
        for line in report_blocks.update(args.update):
            print(line)
        return 0
    stale, summary = report_blocks.check(args.check)
    for line in stale:
        print(line, file=sys.stderr)
    if not stale:
        for line in summary:
            print(line)
    return 1 if stale else 0


def run(args) -> int:
    """Print the tables (or update/check markdown sections); 1 when --check finds a stale section."""
    if args.update or args.check:
        return _markdown_mode(args)
    groups = parse_groups(args.group)
    table = check_table(args.table, groups, args.upto)
    if args.plot is not None and table == "validation":
        raise MjnavError("--plot draws bench results; the validation curves are drawn by scripts/issue21_curves.py plot")
    if not args.files and not groups:
        raise MjnavError("no result file given; pass files of `mjnav bench --json` (or --update/--check MD)")
    json_path = None if args.json is None else check_output_path(args.json, "--json")
    plot = None
    if args.plot is not None:  # checked before any file is read
        import mjnav.eval.report_plot as report_plot  # the bench, torch, matplotlib: only for a plot
        plot = report_plot
        plot.check_plot_path(args.plot)
    model, text = report(args.files, table, groups, upto=args.upto)
    if json_path is not None:
        write_bytes_atomic(json_path, (json.dumps(model, indent=1, allow_nan=False) + "\n").encode(), "--json")
    if plot is not None:
        plot.plot(model, args.plot)
    sys.stdout.write(text)
    return 0
