"""``mjnav train``: train an agent (the paper's DQN or the tabular Q-learning baseline).

Every field of :class:`mjnav.training.dqn.DQNConfig` is a flag (``--eps-decay``,
``--utd-ratio``, ...), with the field's docstring as its help text.

``--tier all`` means all three tiers, as everywhere in mjnav: Q-learning trains
one table over them, cycling episode by episode; DQN trains on a mixture, world
i of each collector batch on tier i mod 3.

``--preset paper`` (the default) is the paper's Table 1 plus the choices it leaves
open; ``--preset best`` is the combination measured best on validation (README's
ablation). Flags given beside a preset override its values.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import typing
from pathlib import Path

from mjnav.agents.dqn import DQN_ROWS
from mjnav.envs.dm import check_seed
from mjnav.errors import MjnavError
from mjnav.io import check_output_dir
from mjnav.sim.tiers import TIERS
from mjnav.training import qlearning
from mjnav.training.dqn import DQNConfig, config_field_docs, load_checkpoint
from mjnav.training.dqn.checkpoint import check_counters
from mjnav.training.dqn.config import PRESETS, TRAIN_TIERS, preset_config
from mjnav.training.dqn import train as train_dqn
from mjnav.training.dqn.publish import publish_weights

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
    if args.agent not in AGENTS:
        raise MjnavError(f"unknown agent {args.agent!r}; trainable agents: {', '.join(AGENTS)}")
    if args.publish_as not in DQN_ROWS:
        raise MjnavError(f"--publish-as must be one of {', '.join(DQN_ROWS)}, got {args.publish_as!r}")
    if args.time_limit is not None and not (math.isfinite(args.time_limit) and args.time_limit > 0):
        raise MjnavError(f"--time-limit must be a positive number of seconds, got {args.time_limit}")
    if args.resume is not None:
        _check_resume_flags(args)
    args.tier = "medium" if args.tier is None else args.tier
    args.seed = 0 if args.seed is None else args.seed
    if args.tier not in TIER_CHOICES:
        raise MjnavError(f"unknown tier {args.tier!r}; valid tiers: {', '.join(TIERS)} (newest version), "
                         f"a versioned id such as medium-v1, all or all-v1")
    check_seed(args.seed, "--seed")
    if args.episodes is not None and args.episodes <= 0:
        raise MjnavError(f"--episodes must be > 0, got {args.episodes}")
    if args.out is not None:
        args.out = str(check_output_dir(args.out, "--out"))
    progress = not args.no_progress
    if args.agent == "qlearning":
        if args.resume or _overrides(args) or args.time_limit is not None or args.publish or args.preset:
            raise MjnavError("--resume, --time-limit, --publish, --preset and DQN flags apply to --agent dqn only")
        out = args.out or f"runs/qlearning-{args.tier}-seed{args.seed}"
        episodes = args.episodes if args.episodes is not None else 2000
        path = qlearning.train(args.tier, episodes, args.seed, out, progress=progress)
        print(f"qlearning: trained; output in {path}")
        return 0

    if args.resume is not None:
        if args.out is not None:
            raise MjnavError("pass either --out (new run) or --resume DIR, not both")
        overrides = _overrides(args) + (["preset"] if args.preset is not None else [])
        if overrides:
            raise MjnavError(f"a resumed run keeps its own configuration; drop "
                             f"{', '.join('--' + n.replace('_', '-') for n in overrides)} (only --episodes may change)")
        run_dir = train_dqn(resume=args.resume, episodes=args.episodes, progress=progress,
                            time_limit_s=args.time_limit)
        return _maybe_publish(args, run_dir)
    run_dir = train_dqn(_dqn_config(args), out_dir=args.out, progress=progress, time_limit_s=args.time_limit)
    return _maybe_publish(args, run_dir)


def _check_resume_flags(args) -> None:
    """A resumed run keeps its own agent, tier and seed: refuse flags that contradict them."""
    if args.agent != "dqn":
        raise MjnavError("--resume continues a DQN run; drop --agent or pass --agent dqn")
    last = Path(args.resume) / "checkpoint" / "last.pt"
    if not last.exists() and (Path(args.resume) / "config.json").is_file():
        return  # a run that never checkpointed starts again from its config.json (open_run)
    ckpt = load_checkpoint(last)
    check_counters(last, ckpt)
    stored, done = ckpt["config"], int(ckpt["counters"]["episodes"])
    if args.episodes is not None and args.episodes < done:
        raise MjnavError(f"--resume {args.resume}: the run already has {done} episodes, more than --episodes "
                         f"{args.episodes}; a run is not shortened (its best.pt is the best over all of them)")
    for flag, given in (("tier", args.tier), ("seed", args.seed)):
        if given is not None and given != stored[flag]:
            raise MjnavError(f"--resume {args.resume}: the run trains {flag} {stored[flag]!r}, not {given!r}; "
                             f"drop --{flag}")


def _maybe_publish(args, run_dir) -> int:
    """With ``--publish``, ship the finished run's policy; a run stopped early is not shipped."""
    if not args.publish:
        return 0
    counters = load_checkpoint(run_dir / "checkpoint" / "last.pt")
    episodes, target = counters["counters"]["episodes"], counters["config"]["episodes"]
    if episodes < target:
        print(f"not published: the run has {episodes} of {target} episodes; resume it with --publish",
              file=sys.stderr)
        return 0
    path = publish_weights(run_dir, command=" ".join(["mjnav", *sys.argv[1:]]), row=args.publish_as)
    print(f"published {run_dir} as the {args.publish_as} weights: {path}")
    return 0
