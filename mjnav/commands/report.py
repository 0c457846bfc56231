"""``mjnav report``: tables (markdown), a plot and a JSON of ``mjnav bench --json``
result files, and the generated ``<!-- mjnav report: ... -->`` sections of markdown
files (``--update``, ``--check``; the format is in :mod:`mjnav.eval.report`).

The parser loads nothing heavy; the work is :mod:`mjnav.commands.report_impl`
(numpy, scipy; matplotlib and the bench only for ``--plot``), imported when the
command runs."""

from __future__ import annotations

from mjnav.eval.report_args import add_table_arguments


def add_parser(subparsers) -> None:
    """Register ``mjnav report``."""
    p = subparsers.add_parser(
        "report", help="tables, plots and README sections from bench result files",
        description="Markdown tables of `mjnav bench --json` result files: per tier (--table tiers), one "
                    "leaderboard per tier version merging several files (--table leaderboard), the mean "
                    "over training seeds of one agent family (--table seeds), or training runs' validation "
                    "exports, each at its best check, beside a reference agent's (--table validation). "
                    "--update and --check regenerate or verify the sections of markdown files between "
                    "<!-- mjnav report: FILES [OPTIONS] --> and <!-- /mjnav report --> (file paths relative to "
                    "the repository root).")
    add_table_arguments(p)
    p.add_argument("--plot", default=None, metavar="PATH",
                   help="also write a bar chart of SR and SPL per tier with interval whiskers (.png, .svg, ...)")
    p.add_argument("--json", default=None, metavar="PATH", help="also write the tables as JSON to this file")
    p.add_argument("--update", nargs="+", default=None, metavar="MD",
                   help="regenerate every mjnav report section of these markdown files in place")
    p.add_argument("--check", nargs="+", default=None, metavar="MD",
                   help="exit 1 naming each section of these markdown files that differs from its result files")


def run(args) -> int:
    """Print the tables (or update/check markdown sections); 1 when --check finds a stale section."""
    import mjnav.commands.report_impl as impl  # numpy, scipy: not at --help time

    return impl.run(args)
