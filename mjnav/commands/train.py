"""``mjnav train``: train an agent (the paper's DQN or the tabular Q-learning baseline).

Every field of :class:`mjnav.training.dqn.DQNConfig` is a flag (``--eps-decay``,
``--utd-ratio``, ...), with the field's docstring as its help text.

``--tier all`` means all three tiers, as everywhere in mjnav: Q-learning trains
one table over them, cycling episode by episode; DQN trains on a mixture, world
i of each collector batch on tier i mod 3.

``--preset paper`` (the default) is the paper's Table 1 plus the choices it leaves
open; ``--preset best`` is the combination measured best on validation (README's
ablation). Flags given beside a preset override its values.

The parser is built from :class:`~mjnav.training.dqn.config.DQNConfig`, a module that
loads no torch; the training itself is :mod:`mjnav.commands.train_impl`, imported when
the command runs.
"""

from __future__ import annotations

import argparse
import dataclasses
import typing

from mjnav.agents.names import DQN_ROWS
from mjnav.training.dqn.config import PRESETS, TRAIN_TIERS, DQNConfig, config_field_docs, preset_config

AGENTS = ("dqn", "qlearning")
TIER_CHOICES = TRAIN_TIERS
# Flags that name the run rather than the DQN, handled here; the rest map to DQNConfig.
_RUN_FIELDS = ("tier", "episodes", "seed")


def _config_fields():
    hints = typing.get_type_hints(DQNConfig)
    return [(f, hints[f.name]) for f in dataclasses.fields(DQNConfig)], config_field_docs()


def _parse_bool(text: str) -> bool:
    """``true``/``false`` (also 1/0, yes/no, on/off) for boolean config flags."""
    value = str(text).strip().lower()
    if value in ("true", "1", "yes", "on"):
        return True
    if value in ("false", "0", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def add_parser(subparsers) -> None:
    """Register ``mjnav train``."""
    p = subparsers.add_parser(
        "train", help="train an agent (dqn or qlearning)",
        description="Train an agent. DQN flags default to the paper's Table 1; "
                    "see each flag's help for its source.")
    p.add_argument("--agent", default="dqn", help=f"agent to train: {', '.join(AGENTS)} (default dqn)")
    p.add_argument("--tier", default=None,
                   help=f"training tier: {', '.join(TIER_CHOICES)} (all: qlearning trains one table over the "
                        "three tiers, dqn a mixture, world i of a batch on tier i mod 3; default medium)")
    p.add_argument("--preset", default=None,
                   help=f"DQN settings to start from: {', '.join(PRESETS)} (default paper: Table 1 plus its "
                        "open choices; best: the combination measured best on validation)")
    p.add_argument("--episodes", type=int, default=None, help="training episodes (default 2000, paper Table 1)")
    p.add_argument("--seed", type=int, default=None, help="training seed (default 0)")
    p.add_argument("--out", default=None, help="run directory (default runs/<agent>-<tier>-seed<seed>)")
    p.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the run in DIR from its last checkpoint (dqn)")
    p.add_argument("--time-limit", type=float, default=None, metavar="SECONDS",
                   help="stop (checkpointed, resumable) after this much wall time (dqn)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--publish", action="store_true",
                   help="once the run has all its episodes, ship its best.pt as the reference DQN weights "
                        "(agents/weights/dqn_<tier>.pt) with command, seed, wall time and machine in dqn.json")
    p.add_argument("--publish-as", default="dqn", metavar="ROW",
                   help=f"the bench row --publish ships the weights as: {', '.join(DQN_ROWS)} (default dqn)")
    dqn = p.add_argument_group("DQN configuration (mjnav.training.dqn.DQNConfig)")
    fields, docs = _config_fields()
    for f, hint in fields:
        if f.name in _RUN_FIELDS:
            continue
        flag = "--" + f.name.replace("_", "-")
        origin = typing.get_origin(hint)
        if origin is tuple:
            inner = typing.get_args(hint)[0]
            dqn.add_argument(flag, dest=f"cfg_{f.name}", nargs="+", type=inner, default=None,
                             metavar=f.name.upper(),
                             help=f"{docs.get(f.name, '')} (default {' '.join(map(str, f.default))})")
        else:
            dqn.add_argument(flag, dest=f"cfg_{f.name}", type=_parse_bool if hint is bool else hint, default=None,
                             metavar="true|false" if hint is bool else f.name.upper(),
                             help=f"{docs.get(f.name, '')} (default {f.default})")
    p.set_defaults(_train_fields=[f.name for f, _ in fields])


def _overrides(args) -> list[str]:
    """DQNConfig fields given on the command line."""
    return [n for n in args._train_fields if n not in _RUN_FIELDS and getattr(args, f"cfg_{n}", None) is not None]


def _dqn_config(args) -> DQNConfig:
    values = {name: getattr(args, f"cfg_{name}") for name in _overrides(args)}
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
    values["tier"] = args.tier
    values["seed"] = args.seed
    if args.episodes is not None:
        values["episodes"] = args.episodes
    return preset_config(args.preset or "paper", **values)


def run(args: argparse.Namespace) -> int:
    """Dispatch to the chosen agent's trainer."""
    import mjnav.commands.train_impl as impl  # torch, torchrl, mujoco: not at --help time

    return impl.run(args)
