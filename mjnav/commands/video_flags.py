"""The video flags of ``mjnav bench`` (``--video-dir``, ``--videos``, ``--video-view``).

Not a subcommand. Light, as every parser is (``--help`` loads no simulator): what
the flags do is :mod:`mjnav.commands.video_options`, which re-exports this.
"""

from __future__ import annotations

from pathlib import Path

from mjnav.tools.views import VIEWS


def add_video_arguments(parser) -> None:
    """Add ``--video-dir DIR``, ``--videos K`` and ``--video-view`` to an argparse parser."""
    group = parser.add_argument_group("videos")
    group.add_argument("--video-dir", type=Path, default=None,
                       help="write MP4s of the first episodes of each agent into DIR (created if missing)")
    group.add_argument("--videos", type=int, default=None, metavar="K",
                       help="how many episodes per agent and tier to record (default 1 with --video-dir)")
    group.add_argument("--video-view", default="both", choices=VIEWS, help="camera view of the videos")
