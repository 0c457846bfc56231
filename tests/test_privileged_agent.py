"""The privileged reference agent ``astar-oracle``: it runs, is deterministic, gets the
world only through ``reset_episode``, beats plain A* on validation episodes, and the
bench labels it as privileged. The other shipped agents never read ``info["world"]``."""

import pytest

import mjnav
from mjnav.agents.contract import agent_observations
from mjnav.agents.astar_oracle import AStarOracleAgent
from mjnav.agents.registry import PRIVILEGED_AGENTS, SHIPPED_AGENTS, display_name, is_privileged, load_agent
from mjnav.errors import MjnavError
from mjnav.eval import bench
from mjnav.eval.episodes import validation_seeds
from mjnav.eval.rollout import run_episode
from mjnav.tasks.spaces import OUTCOMES

ORACLE = "astar-oracle"
EMPTY = dict(n_static=0, n_moving=0, n_debris_patches=0, n_passages=0, n_chicanes=0)


class _Spy(dict):
    """An info dict that notes which keys were read."""

    def __init__(self, *args):
        super().__init__(*args)
        self.read = set()

    def __getitem__(self, key):
        self.read.add(key)
        return super().__getitem__(key)

    def get(self, key, default=None):
        self.read.add(key)
        return super().get(key, default)

    def items(self):
        self.read.update(self.keys())
        return super().items()

    def values(self):
        self.read.update(self.keys())
        return super().values()


class _SealedWorld:
    """Passes attribute reads through to a World until sealed, then refuses them."""

    def __init__(self, world):
        object.__setattr__(self, "_world", world)
        object.__setattr__(self, "sealed", False)
        object.__setattr__(self, "reads", 0)

    def __getattr__(self, name):
        if self.sealed:
            raise AssertionError(f"world.{name} read after reset_episode")
        object.__setattr__(self, "reads", self.reads + 1)
        return getattr(self._world, name)


class _Watch:
    """Wraps a policy: hands it a spying info dict (and a world sealed after the reset)."""

    def __init__(self, policy, seal_world: bool = False):
        self.policy, self.seal_world = policy, seal_world
        self.infos, self.worlds = [], []

    def reset_episode(self, info):
        spy = _Spy(info)
        if self.seal_world:
            spy["world"] = _SealedWorld(info["world"])
            self.worlds.append(spy["world"])
        self.infos.append(spy)
        if hasattr(self.policy, "reset_episode"):
            self.policy.reset_episode(spy)
        if self.seal_world:
            object.__setattr__(spy["world"], "sealed", True)

    def __call__(self, td):
        return self.policy(td)


def test_oracle_is_shipped_last_and_labelled_privileged():
    assert SHIPPED_AGENTS[-1] == ORACLE and PRIVILEGED_AGENTS == {ORACLE}
    assert display_name(ORACLE) == "A* + mover oracle (privileged)"
    assert is_privileged(ORACLE) and not any(is_privileged(a) for a in SHIPPED_AGENTS[:-1])
    assert isinstance(load_agent(ORACLE, "high-v1"), AStarOracleAgent)
    for name in SHIPPED_AGENTS:
        try:
            policy = load_agent(name, "low-v1")
        except MjnavError:  # the DQN without its weights
            continue
        assert getattr(policy, "privileged", False) == is_privileged(name)


def test_oracle_reads_the_world_only_in_reset_episode():
    seeds = validation_seeds("high-v1", 2)
    env = mjnav.make_env("high-v1", world_seeds=seeds)
    watched = _Watch(load_agent(ORACLE, "high-v1"), seal_world=True)
    sealed = [run_episode(env, watched, ORACLE) for _ in seeds]
    assert all("world" in info.read for info in watched.infos)
    assert all(world.reads > 0 for world in watched.worlds)
    env = mjnav.make_env("high-v1", world_seeds=seeds)
    plain = [run_episode(env, load_agent(ORACLE, "high-v1"), ORACLE) for _ in seeds]
    assert sealed == plain


def test_oracle_needs_the_world():
    spec = mjnav.get_tier("low-v1")
    env = mjnav.make_env("low-v1", world_seeds=[5])
    env.reset()
    with pytest.raises(RuntimeError, match="privileged"):
        AStarOracleAgent().reset_episode({"static_map": env.task.world.static_map, "spec": spec})


def test_other_shipped_agents_do_not_read_the_world():
    for name in SHIPPED_AGENTS:
        if is_privileged(name):
            continue
        try:
            policy = load_agent(name, "medium-v1")
        except MjnavError:  # the DQN without its weights
            continue
        # Each agent on the env the bench builds for it: the blocks it declares.
        env = mjnav.make_env("medium-v1", world_seeds=validation_seeds("medium-v1", 1), max_steps=30,
                             perception=agent_observations(policy, name))
        watched = _Watch(policy)
        run_episode(env, watched, name)
        assert watched.infos and "world" not in watched.infos[0].read, name


def test_oracle_is_deterministic_and_resets_between_episodes():
    seed = validation_seeds("high-v1", 1)
    env = mjnav.make_env("high-v1", world_seeds=seed)
    policy = load_agent(ORACLE, "high-v1")
    first, again = run_episode(env, policy, ORACLE), run_episode(env, policy, ORACLE)
    fresh = run_episode(env, load_agent(ORACLE, "high-v1"), ORACLE)
    assert first == again == fresh
    assert first.outcome in OUTCOMES and first.world_seed == seed[0]


def test_oracle_reaches_the_goal_without_movers():
    env = mjnav.make_env("low-v1", world_seeds=[5], **EMPTY)
    record = run_episode(env, load_agent(ORACLE, "low-v1"), ORACLE)
    assert record.outcome == "success"
    assert record.path_length < 1.3 * record.shortest_path_length


def test_oracle_succeeds_at_least_as_often_as_astar_on_high_validation_episodes():
    seeds = validation_seeds("high-v1", 10)  # never the held-out set
    env = mjnav.make_env("high-v1", world_seeds=seeds)
    successes = {}
    for name in ("astar", ORACLE):
        policy = load_agent(name, "high-v1")
        successes[name] = sum(run_episode(env, policy, name).outcome == "success" for _ in seeds)
    assert successes[ORACLE] >= successes["astar"], successes
    assert successes[ORACLE] >= 9, successes


def test_bench_table_json_and_plot_label_the_oracle(tmp_path):
    document = bench.run_bench(["low-v1"], ["astar", ORACLE], episodes=1, progress=False)
    table = bench.format_table(document, "low-v1")
    lines = table.splitlines()
    row = next(i for i, line in enumerate(lines) if line.startswith("A* + mover oracle (privileged)"))
    assert lines[row + 1].startswith("Note: A* + mover oracle (privileged) sees every mover's future position")
    assert "not a competitor" in lines[row + 1]
    assert "Note:" in bench.format_tier_success_table(document)
    assert list(document["privileged_agents"]) == [ORACLE]
    assert bench.plot_results(document, tmp_path / "plot.png").stat().st_size > 1000
    plain = bench.results_document(document["records"][:1], {"low-v1": _OneEpisodeSet()}, ["astar"])
    assert "Note:" not in bench.format_table(plain, "low-v1") and plain["privileged_agents"] == {}


class _OneEpisodeSet:
    tier, version, id = "low", "v1", "low-v1"

    def __len__(self):
        return 1

