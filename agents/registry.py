"""Agents by name: the shipped baselines and user plug-ins.

``load_agent("astar", tier)`` returns a shipped agent; ``load_agent("pkg.mod:factory",
tier)`` imports ``pkg.mod`` (or a file ``path/to/file.py``) and calls
``factory(tier=tier)``, or ``factory()`` when it takes no ``tier``. The result must
follow the agent contract of :mod:`mjnav.agents.contract`.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import os
import pathlib
import sys

from mjnav.agents import astar, astar_oracle, dqn, qlearning, reactive
from mjnav.agents.names import SHIPPED_AGENTS  # noqa: F401  (defined there, light, for the CLI's parsers)
from mjnav.errors import MjnavError

DISPLAY_NAMES = {"astar": "A*", "qlearning": "Q-learning", "reactive": "Traditional (reactive)", "dqn": "DQN",
                 "dqn-paper": "DQN (paper's agent)", "astar-oracle": "A* + mover oracle (privileged)"}
"""Row labels of the results table (the paper's Table 2 names)."""
PRIVILEGED_AGENTS = frozenset({"astar-oracle"})
"""Shipped agents that read the privileged ``info["world"]`` (see :mod:`mjnav.agents.contract`):
reference ceilings, not competitors; the bench labels them so."""
PRIVILEGED_NOTES = {"astar-oracle": "sees every mover's future position (the world's mover paths): "
                                    "a ceiling for context, not a competitor"}
"""What each privileged agent knows that the others do not, for the bench's footnotes."""


def display_name(name: str) -> str:
    """Table label of an agent."""
    return DISPLAY_NAMES.get(name, name)


def is_privileged(name: str) -> bool:
    """Whether ``name`` is a shipped privileged reference agent."""
    return name in PRIVILEGED_AGENTS


def _load_dqn(tier: str, row: str = "dqn"):
    try:
        return dqn.load_policy(tier, row)
    except MjnavError as e:
        raise MjnavError(f"the {row} weights are not available for tier {tier!r}: {e}") from None
    except (FileNotFoundError, OSError) as e:
        raise MjnavError(f"the {row} weights are not available for tier {tier!r}: {e}") from None


def _load_dqn_paper(tier: str):
    return _load_dqn(tier, "dqn-paper")


_FACTORIES = {"astar": astar.make_policy, "qlearning": qlearning.make_policy, "reactive": reactive.make_policy,
              "dqn": _load_dqn, "dqn-paper": _load_dqn_paper, "astar-oracle": astar_oracle.make_policy}
"""Shipped agent name -> ``factory(tier)``."""


def _import_plugin_module(module_name: str):
    if module_name.endswith(".py"):
        path = pathlib.Path(module_name)
        if not path.is_file():
            raise MjnavError(f"agent plug-in file {module_name!r} does not exist")
        spec = importlib.util.spec_from_file_location(f"mjnav_plugin_{path.stem}", path)
        module = importlib.util.module_from_spec(spec)
        try:
            spec.loader.exec_module(module)
        except Exception as e:
            raise MjnavError(f"agent plug-in {module_name!r} failed to import: {type(e).__name__}: {e}") from None
        return module
    # Like ``python -m``: modules under the current directory are importable.
    if os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as e:
        raise MjnavError(f"agent plug-in module {module_name!r} does not import: {e}") from None
    except Exception as e:
        raise MjnavError(f"agent plug-in module {module_name!r} failed to import: {type(e).__name__}: {e}") from None


def load_plugin(spec: str, tier: str):
    """Policy from a ``module:factory`` string."""
    module_name, _, factory_name = spec.rpartition(":")
    if not module_name or not factory_name:
        raise MjnavError(f"agent plug-in must look like 'package.module:factory', got {spec!r}")
    module = _import_plugin_module(module_name)
    factory = getattr(module, factory_name, None)
    if factory is None or not callable(factory):
        raise MjnavError(f"agent plug-in module {module_name!r} has no callable {factory_name!r}")
    try:
        params = inspect.signature(factory).parameters
    except (TypeError, ValueError):
        params = {}
    takes_tier = "tier" in params or any(p.kind == p.VAR_KEYWORD for p in params.values())
    try:
        policy = factory(tier=tier) if takes_tier else factory()
    except MjnavError:
        raise
    except Exception as e:
        raise MjnavError(f"agent plug-in factory {spec!r} raised {type(e).__name__}: {e}") from None
    if policy is None or not callable(policy):
        raise MjnavError(f"agent plug-in factory {spec!r} returned {type(policy).__name__}, not a policy "
                         f"(a callable mapping a TensorDict to one with 'action')")
    return policy


DQN_WEIGHTS_PREFIX = "dqn@"
"""``dqn@PATH`` names the DQN policy of a weights file, e.g. a training run's
``checkpoint/best.pt``: how a run is scored on the held-out sets."""


def load_agent(name_or_path: str, tier: str):
    """A policy for a shipped agent name, ``dqn@WEIGHTS.pt`` or a ``module:factory`` plug-in, for ``tier``."""
    if not isinstance(name_or_path, str) or not name_or_path.strip():
        raise MjnavError(f"agent name must be a non-empty string, got {name_or_path!r}")
    name = name_or_path.strip()
    if name in _FACTORIES:
        return _FACTORIES[name](tier)
    if name.startswith(DQN_WEIGHTS_PREFIX):
        return dqn.policy_from_weights(name[len(DQN_WEIGHTS_PREFIX):])
    if ":" in name:
        return load_plugin(name, tier)
    raise MjnavError(f"unknown agent {name!r}; shipped agents: {', '.join(SHIPPED_AGENTS)}, "
                     f"dqn@WEIGHTS.pt, or a plug-in 'package.module:factory'")


def available_agents(tier: str) -> tuple[list[str], dict[str, str]]:
    """Shipped agents that load for ``tier``, and why the others do not."""
    ok, missing = [], {}
    for name in SHIPPED_AGENTS:
        try:
            load_agent(name, tier)
        except MjnavError as e:
            missing[name] = str(e)
        else:
            ok.append(name)
    return ok, missing
