"""What ``mjnav train`` does once its arguments are parsed (:func:`run`): the heavy half of
:mod:`mjnav.commands.train`, which imports this module only when the command runs."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from mjnav.agents.dqn import DQN_ROWS
from mjnav.commands.train import AGENTS, TIER_CHOICES, _dqn_config, _overrides
from mjnav.envs.dm import check_seed
from mjnav.errors import MjnavError
from mjnav.io import check_output_dir
from mjnav.sim.tiers import TIERS
from mjnav.training import qlearning
from mjnav.training.dqn import load_checkpoint
from mjnav.training.dqn.checkpoint import check_counters, run_checkpoint
from mjnav.training.dqn import train as train_dqn
from mjnav.training.dqn.publish import publish_weights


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
    last = run_checkpoint(args.resume)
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
    counters = load_checkpoint(run_checkpoint(run_dir))
    episodes, target = counters["counters"]["episodes"], counters["config"]["episodes"]
    if episodes < target:
        print(f"not published: the run has {episodes} of {target} episodes; resume it with --publish",
              file=sys.stderr)
        return 0
    path = publish_weights(run_dir, command=" ".join(["mjnav", *sys.argv[1:]]), row=args.publish_as)
    print(f"published {run_dir} as the {args.publish_as} weights: {path}")
    return 0
