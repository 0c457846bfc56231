"""Behaviour is unchanged by refactoring: every shipped agent replays the episodes
recorded in ``tests/data/golden_episodes.json`` bit for bit (records, physics
statistics included, and a hash of every observation and reward).

The recordings are of the v1 tiers; bare tier names mean the newest version, so the
replay pins ``low-v1``, ``medium-v1``, ``high-v1``."""

from __future__ import annotations

import hashlib
import json
import pathlib

import numpy as np
import pytest

from mjnav.agents.registry import SHIPPED_AGENTS, load_agent
from mjnav.envs.dm import make_env
from mjnav.eval.episodes import load_episode_set
from mjnav.eval.rollout import run_episode

GOLDEN = json.loads((pathlib.Path(__file__).parent / "data" / "golden_episodes.json").read_text())
GOLDEN_VERSION = "v1"
"""The tier version the golden episodes were recorded on."""


def replay(tier: str, n: int) -> list[dict]:
    """Records (plus ``trajectory_sha256``) of every shipped agent on the first ``n``
    held-out episodes of ``tier`` (a name or a versioned id such as ``low-v1``), in
    (agent, episode) order."""
    episode_set = load_episode_set(tier, n, verify=False)
    env = make_env(tier, world_seeds=list(episode_set.seeds))
    out = []
    for agent in SHIPPED_AGENTS:
        policy = load_agent(agent, tier)
        for _ in range(n):
            digest = hashlib.sha256()

            def on_step(env, timestep, digest=digest):
                for key in sorted(timestep.observation):
                    digest.update(np.ascontiguousarray(timestep.observation[key]).tobytes())
                digest.update(np.float64(timestep.reward or 0.0).tobytes())

            record = run_episode(env, policy, agent, on_step=on_step).to_dict()
            record["trajectory_sha256"] = digest.hexdigest()
            out.append(record)
    return out


@pytest.mark.parametrize("tier", sorted(GOLDEN["tiers"]))
def test_shipped_agents_replay_recorded_episodes_bit_for_bit(tier):
    expected = GOLDEN["tiers"][tier]
    assert {r["tier_version"] for r in expected} == {GOLDEN_VERSION}
    actual = replay(f"{tier}-{GOLDEN_VERSION}", GOLDEN["episodes_per_tier"])
    assert len(actual) == len(expected)
    for got, want in zip(actual, expected):
        assert got == want, f"{tier}-{GOLDEN_VERSION} {want['agent']} world {want['world_seed']} changed"
