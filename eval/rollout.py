"""The one loop that runs a policy through an episode.

Bench, evaluation while training and video rendering all call
:func:`run_episode`, so an episode means the same thing everywhere. It is also
the one guard at the agent boundary: whatever an agent does inside a call (raise,
``sys.exit``, write a bad action, hang past the per-step time limit) becomes one
MjnavError naming the agent, the tier and the world seed.
"""

from __future__ import annotations

import math
import os
from typing import Callable, Optional

import numpy as np
import torch
from tensordict import TensorDict

import mjnav.supervisor as supervisor
from mjnav.agents.registry import load_agent
from mjnav.errors import MjnavError
from mjnav.eval.agent_clock import DEFAULT_AGENT_STEP_TIMEOUT_S, AgentClock, AgentStepTimeout
from mjnav.eval.records import PHYSICS_STATS, EpisodeRecord
from mjnav.tasks.perception import ACTION_MASK, PERCEPTION_OPTIONS
from mjnav.tasks.spaces import N_ACTIONS

MAX_AGENT_STEP_TIMEOUT_S = 86400.0
"""The longest per-step limit accepted (the system's interval timer takes no more than this
reliably; 0 turns the limit off)."""
_EXPECTED = f"an action is an integer index in 0..{N_ACTIONS - 1} or a one-hot of {N_ACTIONS}"


OPTIONAL_OBSERVATION_KEYS = tuple(k for k in PERCEPTION_OPTIONS if k not in ("pose", "goal"))
"""Perception blocks (``mjnav.tasks.perception``) passed through, under their own
names, when the environment was built with them."""


def observation_tensordict(observation: dict) -> TensorDict:
    """dm_env observation dict to the TensorDict agents read.

    Keys: ``observation`` (the 12-value state), ``lidar``, ``pose``, ``goal``, and
    every optional block the observation has (an environment built with
    ``perception=(...)``, see :data:`OPTIONAL_OBSERVATION_KEYS`), all float32 but
    ``action_mask``, which is bool (as TorchRL's ``action_mask_key`` reads it).
    """
    td = {
        "observation": torch.as_tensor(np.asarray(observation["state"], np.float32)),
        "lidar": torch.as_tensor(np.asarray(observation["lidar"], np.float32)),
        "pose": torch.as_tensor(np.asarray(observation["pose"], np.float32)),
        "goal": torch.as_tensor(np.asarray(observation["goal"], np.float32)),
    }
    for key in OPTIONAL_OBSERVATION_KEYS:
        if key in observation:
            td[key] = torch.as_tensor(np.asarray(observation[key], np.float32) if key != ACTION_MASK
                                      else np.asarray(observation[key]) > 0.5)
    return TensorDict(td, batch_size=[])


def action_from_tensordict(td, agent: str = "policy") -> int:
    """The discrete action a policy wrote: an integer index or an exact one-hot of 4.

    An index is a Python or numpy integer, or an integer tensor of one element;
    a one-hot is a tensor of shape (4,) with one 1 and three 0s (any dtype, bool
    included: TorchRL's ``OneHot`` spec is bool). Booleans, floats (even 2.0), NaN,
    other vectors (probabilities, logits, [1, 1, 0, 0]) and other shapes raise
    MjnavError naming the agent.
    """
    if td is None or not hasattr(td, "keys") or "action" not in td.keys():
        raise MjnavError(f"agent {agent!r} wrote no 'action' key into the TensorDict")
    action = td["action"]
    if isinstance(action, (bool, np.bool_)):
        raise MjnavError(f"agent {agent!r} wrote the boolean action {action!r}; {_EXPECTED}")
    if isinstance(action, (int, np.integer)):
        action = torch.tensor(int(action))
    elif isinstance(action, np.ndarray):
        if action.dtype.kind not in "biuf":  # object, str, bytes, datetime, complex, structured
            raise MjnavError(f"agent {agent!r} wrote a numpy array of dtype {action.dtype}; {_EXPECTED}")
        action = torch.from_numpy(np.ascontiguousarray(action))
    if not isinstance(action, torch.Tensor):
        raise MjnavError(f"agent {agent!r} wrote an action of type {type(action).__name__}; {_EXPECTED}")
    if action.is_meta or action.layout != torch.strided or action.is_quantized:
        kind = "meta" if action.is_meta else ("quantized" if action.is_quantized else str(action.layout))
        raise MjnavError(f"agent {agent!r} wrote a {kind} tensor, which holds no plain values; {_EXPECTED}")
    action = action.detach()
    if action.device.type != "cpu":
        action = action.cpu()
    if action.numel() == 1 and action.dim() <= 1:
        if action.dtype == torch.bool:
            raise MjnavError(f"agent {agent!r} wrote the boolean action {action.item()!r}; {_EXPECTED}")
        if action.dtype.is_floating_point or action.dtype.is_complex:
            raise MjnavError(f"agent {agent!r} wrote action {action.item()!r} of dtype {action.dtype}; "
                             f"{_EXPECTED} (cast it with .long())")
        value = int(action.item())
        if not 0 <= value < N_ACTIONS:
            raise MjnavError(f"agent {agent!r} wrote action {value}; valid actions are 0..{N_ACTIONS - 1}")
        return value
    if tuple(action.shape) == (N_ACTIONS,) and not action.dtype.is_complex:
        values = action.detach().cpu()
        ones = values == 1
        if bool((ones | (values == 0)).all()) and int(ones.sum()) == 1:
            return int(torch.nonzero(ones)[0, 0])
        raise MjnavError(f"agent {agent!r} wrote {values.tolist()}, not a one-hot of {N_ACTIONS} "
                         f"(exactly one 1 and three 0s); {_EXPECTED}")
    raise MjnavError(f"agent {agent!r} wrote an action of shape {tuple(action.shape)}; {_EXPECTED}")


def describe_exception(e: BaseException) -> str:
    """``Type: message`` of an exception, even one whose ``str()`` itself raises."""
    try:
        text = str(e)
    except BaseException:  # noqa: BLE001 - an agent's exception may do anything in __str__
        text = "<its message could not be read>"
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


def _leave_if_forked(owner: int) -> None:
    # An agent that forked: the copy must not run the rest of the command (print tables,
    # write results) a second time. It ends here, silently; the original carries on.
    if os.getpid() != owner:
        os._exit(0)


def _agent_call(clock: AgentClock, agent: str, where: Callable[[], str], fn: Callable, *args):
    """``clock.call(fn, *args)``; anything the agent raises, exit included, becomes one MjnavError."""
    owner = os.getpid()
    clock.describe = lambda: f"agent {agent!r} ({where()})"
    try:
        with supervisor.agent_call():
            result = clock.call(fn, *args)
        _leave_if_forked(owner)
        return result
    except BaseException as e:
        _leave_if_forked(owner)
        if (clock.outer_fired or (isinstance(e, KeyboardInterrupt) and clock.interrupted)
                or isinstance(e, supervisor.Terminated)):
            raise  # someone else's timer handler, a real Ctrl-C, SIGTERM: not the agent's doing
        if isinstance(e, AgentStepTimeout):
            message = (f"agent {agent!r} took longer than {clock.limit:g} s on one call ({where()}); "
                       "a hung agent? raise the limit with --agent-step-timeout SECONDS")
        elif isinstance(e, SystemExit):
            message = f"agent {agent!r} exited (sys.exit({e.code!r})) on {where()}; an agent must return an action"
        else:
            detail = str(e) if isinstance(e, MjnavError) else describe_exception(e)
            message = f"agent {agent!r} failed on {where()}: {detail}"
        raise MjnavError(message) from None


def check_step_timeout(value, what: str = "agent step timeout") -> Optional[float]:
    """A per-step limit in seconds: a positive finite number, or 0 / None for no limit."""
    if value is None:
        return None
    try:
        seconds = float(value)
    except (TypeError, ValueError):
        seconds = math.nan
    if isinstance(value, bool) or not math.isfinite(seconds) or seconds < 0:
        raise MjnavError(f"{what} must be a number of seconds >= 0 (0: no limit), got {value!r}")
    if seconds > MAX_AGENT_STEP_TIMEOUT_S:
        raise MjnavError(f"{what} must be at most {MAX_AGENT_STEP_TIMEOUT_S:g} s (a day; 0: no limit), got {value!r}")
    return seconds or None


def run_episode(env, policy: Callable, agent_name: str = "policy", on_step: Optional[Callable] = None,
                step_timeout: Optional[float] = DEFAULT_AGENT_STEP_TIMEOUT_S) -> EpisodeRecord:
    """Reset ``env`` and run ``policy`` until the episode ends.

    ``policy`` maps a TensorDict (see :func:`observation_tensordict`) to one with
    ``action``. If it has a ``reset_episode(info)`` method, that is called first
    with ``info = {"static_map": ..., "spec": ..., "world": ...}``: the episode's
    known static map, for planners, and the tier spec. ``info["world"]`` (the
    episode's :class:`~mjnav.sim.world.World`, movers' future positions included)
    is **privileged**: the benchmark's agents must not read it; only agents
    labelled privileged (:data:`mjnav.agents.registry.PRIVILEGED_AGENTS`, reference
    ceilings such as ``astar-oracle``) do. ``on_step(env, timestep)`` is called
    after the reset and after every step (renderers use it).

    Each agent call may take ``step_timeout`` seconds of wall clock (None: no
    limit; see :class:`AgentClock`). An agent that raises, exits, writes an invalid
    action (see :func:`action_from_tensordict`) or runs out of time raises one
    MjnavError naming the agent, the tier and the world seed.

    The record carries the task's ``episode_stats`` (max |roll| and |pitch|, mean
    wheel slip, motor energy) as of the episode's end.
    """
    step_timeout = check_step_timeout(step_timeout)
    timestep = env.reset()
    task = env.task
    world = task.world
    spec = task.spec

    def where() -> str:
        return f"{spec.id} world seed {world.seed} at step {task.step_count}"

    total = 0.0
    supervisor.doing(f"running agent {agent_name!r} on {spec.id} world seed {world.seed}")
    try:
        with AgentClock(step_timeout) as clock, torch.no_grad():
            if hasattr(policy, "reset_episode"):
                _agent_call(clock, agent_name, lambda: f"{spec.id} world seed {world.seed} in reset_episode",
                            policy.reset_episode, {"static_map": world.static_map, "spec": spec, "world": world})
            if on_step is not None:
                on_step(env, timestep)
            while not timestep.last():
                td = _agent_call(clock, agent_name, where, policy, observation_tensordict(timestep.observation))
                try:
                    action = action_from_tensordict(td, agent_name)
                except MjnavError as e:
                    raise MjnavError(f"{e} ({where()})") from None
                timestep = env.step(action)
                total += float(timestep.reward)
                if on_step is not None:
                    on_step(env, timestep)
    finally:
        supervisor.doing(None)
    stats = task.episode_stats
    return EpisodeRecord(
        tier=spec.name, tier_version=spec.version, world_seed=world.seed, agent=agent_name,
        outcome=task.outcome or "diverged", steps=task.step_count, time_s=task.step_count * spec.control_dt,
        path_length=task.path_length, shortest_path_length=world.shortest_path_length,
        straight_line=float(math.hypot(*(world.goal - world.start[:2]))), episode_return=total,
        **{name: float(stats[name]) for name in PHYSICS_STATS},
    )


def load_agent_guarded(agent: str, tier: str, timeout: Optional[float] = DEFAULT_AGENT_STEP_TIMEOUT_S):
    """``load_agent``, with a plug-in that exits, raises a BaseException or runs past
    ``timeout`` seconds (None or 0: no limit) while it loads reported as one MjnavError
    (``load_agent`` itself reports Exceptions)."""
    timeout = check_step_timeout(timeout)
    supervisor.doing(f"loading agent {agent!r} for tier {tier!r}")
    try:
        with AgentClock(timeout) as clock, supervisor.agent_call():
            return clock.call(load_agent, agent, tier)
    except (MjnavError, KeyboardInterrupt, supervisor.Terminated):
        raise
    except AgentStepTimeout:
        raise MjnavError(f"agent {agent!r} took longer than {timeout:g} s to load for tier {tier!r}; a hung "
                         "factory? raise the limit with --agent-step-timeout SECONDS") from None
    except SystemExit as e:
        raise MjnavError(f"agent {agent!r} exited (sys.exit({e.code!r})) while loading for tier {tier!r}") from None
    except BaseException as e:
        raise MjnavError(f"agent {agent!r} failed to load for tier {tier!r}: {describe_exception(e)}") from None
    finally:
        supervisor.doing(None)
