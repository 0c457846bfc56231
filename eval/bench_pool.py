"""The bench's worker processes: one chunk of held-out episodes per task.

:func:`run_chunk` runs every agent on some episodes of one tier in one process (the
bench calls it directly, in spawned worker processes, or as a Ray task);
:func:`run_pool` deals chunks to a pool of spawned workers. A worker ignores Ctrl-C
(the bench ends the pool), dies with the bench if that is killed, and reports an agent
that escaped its time limit through the progress queue before it ends.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import queue
import signal
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Callable, Optional, Sequence

import torch

import mjnav.supervisor as supervisor
from mjnav.agents.contract import agent_observations
from mjnav.envs.dm import make_env
from mjnav.errors import MjnavError
from mjnav.eval import agent_clock
from mjnav.eval.episodes import EpisodeSet, check_world
from mjnav.eval.rollout import DEFAULT_AGENT_STEP_TIMEOUT_S, load_agent_guarded, run_episode
from mjnav.sim.tiers import get_tier


def run_chunk(tier: str, episode_set: EpisodeSet, agents: Sequence[str],
              on_episode: Optional[Callable[[], None]] = None,
              agent_step_timeout: Optional[float] = DEFAULT_AGENT_STEP_TIMEOUT_S) -> list[dict]:
    """Run every agent on the given held-out episodes of one tier, in one process.

    Checks each world against its entry in ``episode_set`` (bit for bit, or its
    signature within the tolerance), so a changed benchmark is caught here as well
    as by the loader. Returns record dicts in
    (agent, episode) order. An agent that fails, exits or hangs past
    ``agent_step_timeout`` seconds on one step raises one MjnavError (see ``run_episode``).
    """
    envs = {}  # one env per set of declared observation blocks
    spec = get_tier(tier)
    out = []
    for agent in agents:
        policy = load_agent_guarded(agent, tier, agent_step_timeout)
        blocks = agent_observations(policy, agent)
        if blocks not in envs:
            envs[blocks] = make_env(tier, world_seeds=list(episode_set.seeds), perception=blocks)
        env = envs[blocks]
        for i, seed in enumerate(episode_set.seeds):
            record = run_episode(env, policy, agent, step_timeout=agent_step_timeout)
            world = env.task.world
            if world.seed != seed:
                raise RuntimeError(f"episode ran world seed {world.seed}, expected {seed}")
            check_world(episode_set, spec, i, world)
            out.append(record.to_dict())
            if on_episode is not None:
                on_episode()
    return out


_progress_queue = None


def _init_worker(progress_queue) -> None:
    # Spawned workers inherit the parent's environment (MUJOCO_GL included).
    global _progress_queue
    _progress_queue = progress_queue
    torch.set_num_threads(1)
    # Ctrl-C is the bench's to handle (it ends the pool); a worker whose bench process
    # died (SIGTERM, SIGHUP, SIGKILL) ends with it instead of running on.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    supervisor.die_with_parent()
    agent_clock.hard_timeout_handler = _report_and_end


def _report_and_end(message: str) -> None:
    # A worker's agent escaped its time limit: the bench process reports the message
    # (one line) and ends the pool; this worker ends now.
    _progress_queue.put(("error", message))
    _progress_queue.close()
    _progress_queue.join_thread()
    os._exit(2)


def _worker_chunk(tier, episode_set, agents, agent_step_timeout):
    return run_chunk(tier, episode_set, agents, on_episode=lambda: _progress_queue.put(1),
                     agent_step_timeout=agent_step_timeout)


def _abort_pool(pool) -> None:
    """Stop a failed bench at once: cancel the queued chunks, end the running workers."""
    # Taken before shutdown(), which forgets them.
    processes = list((getattr(pool, "_processes", None) or {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(5)
    if manager is not None:  # so that no thread of the pool outlives the command
        manager.join(5)


def run_pool(jobs, workers: int, bar) -> list:
    """The chunks' records, each chunk run by a pool of ``workers`` spawned processes."""
    ctx = multiprocessing.get_context("spawn")
    progress_queue = ctx.Queue()
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker,
                             initargs=(progress_queue,)) as pool:
        futures = [pool.submit(_worker_chunk, **job) for job in jobs]
        try:
            while not all(f.done() for f in futures):
                # The first failed chunk ends the bench: its error is the one reported.
                failed = next((f for f in futures if f.done() and f.exception() is not None), None)
                if failed is not None:
                    failed.result()
                with contextlib.suppress(queue.Empty):
                    _progress(progress_queue.get(timeout=0.2), bar)
            results = [f.result() for f in futures]
        except BrokenProcessPool as e:
            _abort_pool(pool)
            with contextlib.suppress(queue.Empty):  # a worker that said why before it ended
                while True:
                    _progress(progress_queue.get(timeout=0.5), bar)
            raise MjnavError(f"a bench worker process died ({e}); an agent may have called "
                             "os._exit or crashed the interpreter; run with --workers 1 to see "
                             "which agent and episode") from None
        except BaseException:
            _abort_pool(pool)
            raise
    if bar is not None:
        bar.update(bar.total - bar.n)
    return results


def _progress(item, bar) -> None:
    # A worker's message: 1 (an episode done) or ("error", one line).
    if isinstance(item, tuple):
        raise MjnavError(item[1])
    if bar is not None:
        bar.update(1)
