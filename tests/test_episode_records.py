"""Behaviour is unchanged by refactoring: every shipped agent replays the episodes
recorded in ``tests/data/golden_episodes.json``.

Two checks (issue 20):

* **Bit for bit** (records, physics statistics and a hash of every observation and
  reward) on the recording's platform: x86-64 with the simulator of the lock file.
  Measured: mujoco 4.0.1 reproduces all 45 records bit for bit on an AVX2 machine
  and on the AVX-512 machine that recorded them. Elsewhere (another simulator
  release, another architecture) contact dynamics amplify last-bit differences, so
  that check is skipped there, saying why.
* **Statistically**, everywhere: over the records, the median relative difference of
  return, path length, time and energy stays within :data:`MEDIAN_TOLERANCE` and the
  success count within :data:`SUCCESS_TOLERANCE`. It holds under mujoco 4.1.0, whose
  contact model moves every one of the 45 records (19 in steps or outcome; medians
  0.0 %, 0.01 %, 0.0 %, 0.5 %), yet fails when behaviour really changes: a reward
  constant or the wheel motors' gain (the last tests below).

The recordings are of the v1 tiers; bare tier names mean the newest version, so the
replay pins ``low-v1``, ``medium-v1``, ``high-v1``."""

from __future__ import annotations

import hashlib
import json
import pathlib
import platform
import statistics

import numpy as np
import pytest

from mjnav import provenance
from mjnav.agents.contract import agent_observations
from mjnav.agents.registry import SHIPPED_AGENTS, available_agents, load_agent
from mjnav.envs.dm import make_env
from mjnav.eval.episodes import load_episode_set
from mjnav.eval.rollout import run_episode

GOLDEN = json.loads((pathlib.Path(__file__).parent / "data" / "golden_episodes.json").read_text())
GOLDEN_VERSION = "v1"
"""The tier version the golden episodes were recorded on."""
STATISTICS = ("episode_return", "path_length", "time_s", "energy_j")
"""Record fields compared statistically."""
MEDIAN_TOLERANCE = 0.02
"""Largest median relative difference of a field over the records (mujoco 4.1.0: 0.5 % at most)."""
SUCCESS_TOLERANCE = 0.10
"""Largest difference in the success count, as a fraction of the records (at least 2)."""


GOLDEN_AGENTS = tuple(dict.fromkeys(r["agent"] for records in GOLDEN["tiers"].values() for r in records))
"""The agents the golden file records, in its order."""


def replay(tier: str, n: int, agents=GOLDEN_AGENTS, **overrides) -> list[dict]:
    """Records (plus ``trajectory_sha256``) of ``agents`` on the first ``n`` held-out
    episodes of ``tier`` (a name or a versioned id such as ``low-v1``), in (agent,
    episode) order, each in an env with the observation blocks it declares;
    ``overrides`` change the tier spec (the sensitivity tests)."""
    episode_set = load_episode_set(tier, n, verify=False)
    out = []
    for agent in agents:
        policy = load_agent(agent, tier)
        env = make_env(tier, world_seeds=list(episode_set.seeds), perception=agent_observations(policy, agent),
                       **overrides)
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


def statistical_differences(actual: list[dict], expected: list[dict]) -> list[str]:
    """What differs beyond noise between two lists of records of the same episodes
    (empty when they agree statistically; see the module docstring)."""
    assert [(r["agent"], r["world_seed"]) for r in actual] == [(r["agent"], r["world_seed"]) for r in expected]
    problems = []
    for field in STATISTICS:
        rel = [abs(a[field] - e[field]) / max(abs(e[field]), 1.0) for a, e in zip(actual, expected)]
        median = statistics.median(rel)
        if median > MEDIAN_TOLERANCE:
            problems.append(f"{field}: median relative difference {median:.1%} > {MEDIAN_TOLERANCE:.0%}")
    successes = [sum(r["outcome"] == "success" for r in records) for records in (actual, expected)]
    allowed = max(2, round(SUCCESS_TOLERANCE * len(expected)))
    if abs(successes[0] - successes[1]) > allowed:
        problems.append(f"successes: {successes[0]} against the recorded {successes[1]} (at most {allowed} apart)")
    return problems


def _recording_platform() -> "str | None":
    """Why this machine cannot reproduce the recording bit for bit (None when it can)."""
    found = {name: provenance.package_version(name) for name in provenance.PUBLISHED_SIMULATOR}
    if found != provenance.PUBLISHED_SIMULATOR:
        return f"simulator {found} is not the recording's {provenance.PUBLISHED_SIMULATOR} (requirements.lock)"
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return f"{platform.machine()} is not the recording's x86-64"
    return None


@pytest.fixture(scope="module")
def replayed() -> dict:
    """Every tier's replay, run once for both checks."""
    return {tier: replay(f"{tier}-{GOLDEN_VERSION}", GOLDEN["episodes_per_tier"]) for tier in sorted(GOLDEN["tiers"])}


@pytest.mark.parametrize("tier", sorted(GOLDEN["tiers"]))
def test_shipped_agents_replay_recorded_episodes_bit_for_bit(tier, replayed):
    why_not = _recording_platform()
    if why_not is not None:
        pytest.skip(f"bit-for-bit replay needs the recording's platform: {why_not}")
    expected = GOLDEN["tiers"][tier]
    assert {r["tier_version"] for r in expected} == {GOLDEN_VERSION}
    actual = replayed[tier]
    assert len(actual) == len(expected)
    for got, want in zip(actual, expected):
        assert got == want, f"{tier}-{GOLDEN_VERSION} {want['agent']} world {want['world_seed']} changed"


def test_shipped_agents_replay_recorded_episodes_statistically(replayed):
    actual = [r for tier in sorted(GOLDEN["tiers"]) for r in replayed[tier]]
    expected = [r for tier in sorted(GOLDEN["tiers"]) for r in GOLDEN["tiers"][tier]]
    assert statistical_differences(actual, expected) == []


# The statistical check must still fail when behaviour really changes. One tier's
# astar and reactive records (6 episodes) keep these fast.
_SENSITIVITY = ("astar", "reactive")


def _recorded(tier: str) -> list[dict]:
    return [r for r in GOLDEN["tiers"][tier] if r["agent"] in _SENSITIVITY]


def test_statistical_check_fails_on_a_changed_reward_constant():
    # The time penalty -0.5 -> -0.6 per step.
    actual = replay("medium-v1", GOLDEN["episodes_per_tier"], _SENSITIVITY, reward={"time": -0.6})
    problems = statistical_differences(actual, _recorded("medium"))
    assert any(p.startswith("episode_return") for p in problems), problems


def test_statistical_check_fails_on_a_changed_motor_gain(monkeypatch):
    # The wheel motors' velocity gain kv 6 -> 2.
    from mjnav.sim.robot import DiffDriveRobot

    build = DiffDriveRobot._build

    def weaker_motors(self, *args, **kwargs):
        build(self, *args, **kwargs)
        for actuator in self.actuators:
            actuator.kv = 2.0

    monkeypatch.setattr(DiffDriveRobot, "_build", weaker_motors)
    actual = replay("medium-v1", GOLDEN["episodes_per_tier"], _SENSITIVITY)
    problems = statistical_differences(actual, _recorded("medium"))
    assert problems, "a weaker motor went unnoticed"


def test_statistical_check_passes_the_recording_itself():
    records = [r for tier in GOLDEN["tiers"] for r in GOLDEN["tiers"][tier]]
    assert statistical_differences(records, records) == []


def test_every_available_shipped_agent_has_golden_episodes():
    # A shipped agent whose weights exist must be replayed: shipping new weights means
    # re-recording its entries (their provenance in the golden file's "about").
    available, _missing = available_agents("low-v1")
    assert set(GOLDEN_AGENTS) == set(available) and set(GOLDEN_AGENTS) <= set(SHIPPED_AGENTS)
