"""The arguments of ``mjnav report`` that a markdown marker may hold, parsed with the
standard library only: the command's parser (built at ``mjnav --help`` time, before
any heavy import) and :mod:`mjnav.eval.report_blocks` (a marker's arguments) share
them, so that a marker means what the same words mean on the command line."""

from __future__ import annotations

import argparse
import shlex

from mjnav.errors import MjnavError

TABLES = ("tiers", "leaderboard", "seeds", "validation")
"""What ``--table`` can ask for: per-tier tables of every metric, one leaderboard per
tier version (SR / SPL), or means over training seeds with a t interval."""
TABLE_HELP = ("tiers: per tier, each agent's SR %% and SPL with their 95 %% bootstrap intervals, collisions, "
              "tip-overs, stuck, timeouts (default); leaderboard: the files merged into one table per tier "
              "version, SR / SPL per tier, with where each row came from; seeds: files of one agent family "
              "over several training seeds, mean over seeds with a 95 %% t interval; validation: training runs' "
              "validation exports (and a reference agent's validation scores), each run at its best check")
GROUP_HELP = ("with --table seeds, NAME=FILE,FILE,...: these files are one family's training seeds (repeatable; "
              "default: the family and seed are read from a '<family>-s<seed>' part of each file's agent name "
              "or path, e.g. dqn@runs/x/planner-demo-s1/checkpoint/best.pt)")
UPTO_HELP = ("with --table validation: only the validation checks at or before this episode, so that runs of "
             "different lengths are compared on one budget")


def add_table_arguments(parser) -> None:
    """The positional FILES, ``--table`` and ``--group``, on ``parser``."""
    parser.add_argument("files", nargs="*", metavar="FILES", help="result files of `mjnav bench --json`")
    parser.add_argument("--table", default="tiers", metavar="{" + ",".join(TABLES) + "}", help=TABLE_HELP)
    parser.add_argument("--group", action="append", default=[], metavar="NAME=FILE,FILE,...", help=GROUP_HELP)
    parser.add_argument("--upto", type=int, default=None, metavar="EPISODE", help=UPTO_HELP)


def parse_groups(values) -> dict[str, list[str]]:
    """``--group`` values (``NAME=FILE,FILE``) as {name: [file, ...]}, in the order given."""
    groups: dict[str, list[str]] = {}
    for value in values or ():
        name, sep, files = str(value).partition("=")
        name = name.strip()
        paths = [f.strip() for f in files.split(",") if f.strip()]
        if not sep or not name or not paths:
            raise MjnavError(f"--group needs NAME=FILE,FILE,..., got {value!r}")
        if name in groups:
            raise MjnavError(f"--group {name!r} is given twice; list all its files in one --group")
        groups[name] = paths
    return groups


def check_table(table: str, groups: dict, upto: "int | None" = None) -> str:
    """``table`` if it is one of :data:`TABLES` and ``groups`` and ``upto`` fit it; MjnavError otherwise."""
    if table not in TABLES:
        raise MjnavError(f"unknown --table {table!r}; valid: {', '.join(TABLES)}")
    if groups and table != "seeds":
        raise MjnavError(f"--group only applies to --table seeds, not --table {table}")
    if upto is not None and table != "validation":
        raise MjnavError(f"--upto only applies to --table validation, not --table {table}")
    if upto is not None and upto < 1:
        raise MjnavError(f"--upto must be a positive episode number, got {upto}")
    return table


class _MarkerParser(argparse.ArgumentParser):
    def error(self, message: str):
        raise MjnavError(" ".join(message.split()))


def parse_marker(text: str) -> tuple[list[str], str, dict[str, list[str]], "int | None"]:
    """(files, table, groups, upto) of a marker's arguments (shell words, e.g.
    ``results/v2.json --table leaderboard``); MjnavError when they are not valid."""
    try:
        words = shlex.split(text)
    except ValueError as e:
        raise MjnavError(f"cannot split the marker's arguments {text.strip()!r}: {e}") from None
    parser = _MarkerParser(prog="mjnav report", add_help=False)
    add_table_arguments(parser)
    args = parser.parse_args(words)
    groups = parse_groups(args.group)
    table = check_table(args.table, groups, args.upto)
    if not args.files and not groups:
        raise MjnavError("the marker names no result file")
    return list(args.files), table, groups, args.upto
