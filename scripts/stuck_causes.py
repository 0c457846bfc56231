#!/usr/bin/env python
"""Where and how an agent ends stuck on the v2 validation worlds (never the held-out sets).

    python scripts/stuck_causes.py --agent dqn --tiers low-v2,medium-v2,high-v2 --episodes 50
    python scripts/stuck_causes.py --agent astar --tiers high-v2
    python scripts/stuck_causes.py --agent dqn@runs/RUN/checkpoint/best.pt --no-stop
    python scripts/stuck_causes.py --agent dqn@runs/RUN/checkpoint/best.pt --stop-gate

For every stuck ending it prints one JSON line: the world seed, the step, the goal distance,
the agent's actions over the stuck window (forward, left, right, stop), and the ground under
the robot's last position: whether A*'s static map marks any cell within the robot's
footprint radius occupied (on v2 the untraversable ground is in that map), the cell's
traversability cost, slope and friction, and the episode's largest pitch. Then a count per
tier of stuck endings on occupied ground and in the open, by the action the agent took
most, and each tier's success rate and SPL. It reads the world (the map, the terrain) only
to describe where the robot stopped; the agent sees what it always sees.

``--no-stop`` (a probe, for DQN agents) takes the agent's greedy action among forward,
left and right only: where its Q-values pick ``stop``, it takes the next best action.
It asks whether a network's stuck endings spent on ``stop`` are a greedy trap (stopped
in a still scene, it sees the same observation again and stops again). ``--stop-gate``
allows ``stop`` only where A* would take it: a LiDAR hit off the static map (a moving
object, by A*'s own test) within A*'s stop distance inside its front cone, the
``action_mask`` block's test (``mjnav/tasks/wait_gate.py``).
"""

from __future__ import annotations

import argparse
import collections
import json
import sys

import numpy as np

from mjnav.errors import MjnavError

ACTIONS = ("forward", "left", "right", "stop")


class _Recorder:
    """Wraps a policy and keeps the actions it chose in the current episode; with
    ``stop="never"`` or ``"gate"`` it takes the greedy action with ``stop`` masked
    (always, or where A* would not stop)."""

    def __init__(self, policy, stop: str = "any"):
        self.policy, self.actions, self.stop, self.env = policy, [], stop, None

    def reset_episode(self, info):
        self.actions = []
        if hasattr(self.policy, "reset_episode"):
            self.policy.reset_episode(info)

    def __call__(self, td):
        out = self.policy(td)
        if self.stop == "never" or (self.stop == "gate" and not _astar_would_stop(self.env)):
            if "action_value" not in out.keys():
                raise MjnavError("--no-stop and --stop-gate need an agent that writes action_value (a DQN)")
            values = out["action_value"].clone()
            values[..., ACTIONS.index("stop")] = -float("inf")
            out.set("action", values.argmax(-1))
        self.actions.append(int(out["action"]))
        return out


def _astar_would_stop(env) -> bool:
    # A*'s wait test (mjnav/tasks/wait_gate.py, the A* agent's own) on what A* is given.
    from mjnav.tasks.spaces import STOP
    from mjnav.tasks.wait_gate import action_mask

    task = env.task
    return bool(action_mask(task._obs["lidar"], task._obs["pose"], task.world.static_map,
                            task.spec.lidar.max_range)[STOP])


def _finite(value) -> "float | None":
    # The cell's traversability cost, None where untraversable (infinite).
    value = float(value)
    return round(value, 2) if np.isfinite(value) else None


def stuck_endings(agent: str, tier: str, episodes: int, stop: str = "any", records: "list | None" = None):
    from mjnav.agents.contract import agent_observations
    from mjnav.agents.registry import load_agent
    from mjnav.envs.dm import make_env
    from mjnav.eval.episodes import load_episode_set
    from mjnav.eval.rollout import run_episode

    policy = load_agent(agent, tier)
    seeds = list(load_episode_set(tier, episodes, split="validation").seeds)
    env = make_env(tier, seed=0, world_seeds=seeds, perception=agent_observations(policy, agent))
    recorder = _Recorder(policy, stop)
    recorder.env = env
    window = int(round(env.task.spec.stuck_time_s / env.task.spec.control_dt))
    for _ in seeds:
        record = run_episode(env, recorder, agent)
        if records is not None:
            records.append(record)
        if record.outcome != "stuck":
            continue
        task, world = env.task, env.task.world
        sm, trav = world.static_map, world.traversability
        xy = np.asarray(task._obs["pose"][:2], float)
        r, c = sm.world_to_cell(xy)
        reach = int(np.ceil(world.spec.robot.footprint_radius / sm.cell_size))
        near = sm.occupancy[max(r - reach, 0):r + reach + 1, max(c - reach, 0):c + reach + 1]
        counts = collections.Counter(recorder.actions[-window:])
        yield {"tier": tier, "seed": world.seed, "step": record.steps, "goal_distance": round(task._goal_distance, 2),
               "actions": {name: counts.get(i, 0) for i, name in enumerate(ACTIONS)},
               "occupied_within_footprint": bool(near.any()), "cost": _finite(sm.cost[r, c]),
               "slope": round(float(trav.slope[r, c]), 3), "friction": round(float(trav.friction[r, c]), 2),
               "max_pitch_deg": round(record.max_pitch_deg, 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agent", default="dqn")
    parser.add_argument("--tiers", default="low-v2,medium-v2,high-v2")
    parser.add_argument("--episodes", type=int, default=50, help="validation worlds per tier")
    parser.add_argument("--no-stop", action="store_true",
                        help="probe: take the greedy action among forward, left and right only (DQN agents)")
    parser.add_argument("--stop-gate", action="store_true",
                        help="probe: allow stop only where A* would (a moving object close ahead; DQN agents)")
    args = parser.parse_args()
    tiers = [t for t in args.tiers.split(",") if t]
    if not tiers or any(not t.endswith("-v2") for t in tiers):
        raise MjnavError(f"--tiers takes v2 tier ids (low-v2, medium-v2, high-v2), got {args.tiers!r}")
    if args.episodes < 1:
        raise MjnavError(f"--episodes must be at least 1, got {args.episodes}")
    from mjnav.eval.metrics import spl

    if args.no_stop and args.stop_gate:
        raise MjnavError("--no-stop and --stop-gate exclude each other")
    stop = "never" if args.no_stop else "gate" if args.stop_gate else "any"
    summary, records = collections.Counter(), {tier: [] for tier in tiers}
    for tier in tiers:
        for ending in stuck_endings(args.agent, tier, args.episodes, stop, records[tier]):
            print(json.dumps(ending), flush=True)
            where = "occupied" if ending["occupied_within_footprint"] else "open"
            most = max(ending["actions"], key=ending["actions"].get)
            summary[(tier, where, most)] += 1
    probe = {"any": "", "never": " (--no-stop)", "gate": " (--stop-gate)"}[stop]
    print(f"\n{args.agent}{probe}: stuck endings on the first {args.episodes} validation worlds per tier")
    for tier in tiers:
        rows = {k[1:]: n for k, n in summary.items() if k[0] == tier}
        total = sum(rows.values())
        parts = ", ".join(f"{where} ground, mostly {most}: {n}" for (where, most), n in sorted(rows.items()))
        print(f"  {tier}: {total}" + (f" ({parts})" if parts else ""))
    for tier in tiers:
        done = records[tier]
        sr = 100.0 * sum(r.success for r in done) / len(done)
        print(f"  {tier}: SR {sr:.0f} %, SPL {spl(done):.3f} over {len(done)} episodes")


if __name__ == "__main__":
    try:
        main()
    except MjnavError as e:
        print(f"stuck_causes: error: {e}", file=sys.stderr)
        sys.exit(2)
