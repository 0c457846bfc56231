"""What ``mjnav perf`` does once its arguments are parsed (:func:`run`): the heavy half of
:mod:`mjnav.commands.perf`, which imports this module only when the command runs."""

from __future__ import annotations

from mjnav.errors import MjnavError
from mjnav.io import check_output_path, write_json_atomic
from mjnav.sim.tiers import expand_tiers
from mjnav.tools.perf import measure_env_speed
from mjnav.tools.perf_train import format_report, run_train_perf

MAX_STEPS = 1_000_000
"""Upper bound on ``--steps`` and ``--frames``."""


def run(args) -> int:
    """Measure env speed (or, with ``--train``, DQN training speed) per tier; print and optionally save."""
    tiers = expand_tiers(args.tier)
    if args.steps <= 0:
        raise MjnavError(f"--steps must be positive, got {args.steps}")
    if args.steps > MAX_STEPS:  # at a few hundred steps per second, more would run for days
        raise MjnavError(f"--steps must be at most {MAX_STEPS} (about an hour per tier at this machine's few hundred "
                         f"control steps per second), got {args.steps}")
    json_path = None if args.json is None else check_output_path(args.json, "--json")  # before measuring
    if args.frames <= 0:
        raise MjnavError(f"--frames must be positive, got {args.frames}")
    if args.frames > MAX_STEPS:
        raise MjnavError(f"--frames must be at most {MAX_STEPS} (hours of training per tier), got {args.frames}")
    if args.train:
        results = []
        for t in tiers:
            results.append(run_train_perf(t, frames=args.frames, seed=args.seed))
            print(format_report(results[-1]))
    else:
        results = []
        for t in tiers:
            r = measure_env_speed(t, steps=args.steps, seed=args.seed, beams=args.beams)
            results.append(r)
            print(f"{r['tier']:>10}  beams {r['beams']:>4}  env {r['env_control_steps_per_s']:8.1f} steps/s  "
                  f"physics-only {r['physics_only_control_steps_per_s']:8.1f} steps/s  ratio {r['ratio']:.3f} "
                  f"(blocks p10-p90 {r['block_ratio_p10']:.3f}-{r['block_ratio_p90']:.3f}, "
                  f"totals {r['ratio_of_totals']:.3f})  resets {r['resets']} ({r['reset_ms'] or 0:.0f} ms each)")
    if json_path is not None:
        write_json_atomic(json_path, results[0] if len(results) == 1 else results, "--json")
    return 0
