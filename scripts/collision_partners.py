"""What each collision ending touches, on the validation worlds: a mover or a static
obstacle, from where (the contact's bearing in the robot's frame) and while doing what
(the last action). Validation only; the held-out sets are not read.

    python scripts/collision_partners.py --tier high-v1 --agents dqn,astar --episodes 50

Writes ``results/issue21/collision_partners_<tier>.json``.
"""

from __future__ import annotations

import argparse
import json
import math
from collections import Counter
from pathlib import Path

from mjnav.agents.contract import agent_observations
from mjnav.agents.registry import load_agent
from mjnav.envs.dm import make_env
from mjnav.errors import MjnavError
from mjnav.eval.episodes import load_episode_set
from mjnav.eval.rollout import run_episode
from mjnav.tasks.spaces import ACTION_NAMES


def _side(bearing_deg: float) -> str:
    b = abs(bearing_deg)
    return "front" if b <= 30 else ("rear" if b >= 150 else "side")


def partners(agent: str, tier: str, episodes: int) -> dict:
    policy = load_agent(agent, tier)
    seeds = list(load_episode_set(tier, episodes, split="validation").seeds)
    env = make_env(tier, seed=0, world_seeds=seeds, perception=agent_observations(policy, agent))
    arena = env.task.arena
    geoms = arena.obstacle_geoms()
    ids = [int(i) for i in env.physics.bind(geoms).element_id]
    mover_bodies = set(arena.mover_bodies)
    kind = {i: ("mover" if g.parent in mover_bodies else "static") for g, i in zip(geoms, ids)}
    endings = []

    def on_step(env, timestep):
        task = env.task
        if not (timestep.last() and task.outcome == "collision"):
            return
        data = env.physics.data
        x, y, yaw = (float(v) for v in timestep.observation["pose"])
        ending = {"world_seed": int(task.world.seed), "step": int(task.step_count),
                  # A brush within a substep may be over by the step's end: no contact left to name.
                  "partner": "gone by the step's end", "side": None, "bearing_deg": None,
                  "last_action": ACTION_NAMES[int(timestep.observation["prev_action"].argmax())]
                  if "prev_action" in timestep.observation else None}
        for contact in data.contact[:data.ncon]:
            hit = next((g for g in (int(contact.geom1), int(contact.geom2)) if g in kind), None)
            if hit is not None:
                px, py = float(contact.pos[0]), float(contact.pos[1])
                bearing = math.degrees(math.remainder(math.atan2(py - y, px - x) - yaw, 2 * math.pi))
                ending.update(partner=kind[hit], side=_side(bearing), bearing_deg=round(bearing, 1))
                break
        endings.append(ending)

    outcomes = Counter(run_episode(env, policy, agent, on_step=on_step).outcome for _ in seeds)
    return {"outcomes": dict(outcomes), "collisions": endings,
            "by_partner": dict(Counter(e["partner"] for e in endings)),
            "by_side": dict(Counter(e["side"] for e in endings if e["side"]))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tier", default="high-v1")
    parser.add_argument("--agents", default="dqn,astar", help="comma-separated bench agent names")
    parser.add_argument("--episodes", type=int, default=50, help="validation episodes (the first N of the set)")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    doc = {"split": "validation", "tier": args.tier, "episodes": args.episodes, "agents": {}}
    for agent in args.agents.split(","):
        try:
            doc["agents"][agent] = result = partners(agent, args.tier, args.episodes)
        except MjnavError as e:  # an unknown agent or tier, a bad episode count: one line, exit 1
            raise SystemExit(f"collision_partners: {e}") from None
        print(f"{agent:>12} {args.tier}: {result['outcomes']} collisions by partner {result['by_partner']}, "
              f"by side {result['by_side']}")
    out = Path(args.out or f"results/issue21/collision_partners_{args.tier}.json")
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(doc, indent=2) + "\n")
    tmp.replace(out)


if __name__ == "__main__":
    main()
