"""Top views of a bench's failed episodes, for the HTML report (:mod:`mjnav.tools.report_html`).

:func:`render_failures` replays each failed episode of a results document as the
bench ran it: the same agent (its name in the document: a shipped name, ``dqn@PATH``
or ``module:factory``), the same tier as the bench was given it, the same world seed
and the agent's declared observation blocks (one environment per tier and agent,
its world seeds in set order, as :func:`mjnav.eval.bench_pool.run_chunk` does). The
episode is followed step by step without drawing (:meth:`EpisodeRenderer.track`)
and only its last state is rendered, from the top camera: the path driven, the last
LiDAR scan, the goal and the caption with the outcome. Episodes are deterministic for
a (tier, world seed, agent), so the picture is the end of the scored episode; the
replay's outcome and step count are returned so that the page can say when it is not.

Rendering uses MuJoCo's offscreen GL (``MUJOCO_GL=egl``, which the ``mjnav`` command
sets before mujoco is imported).
"""

from __future__ import annotations

import collections
import io
import sys
from pathlib import Path
from typing import Mapping, Optional

import imageio.v3 as iio
from tqdm import tqdm

from mjnav.agents.contract import agent_observations
from mjnav.envs.dm import make_env
from mjnav.errors import MjnavError
from mjnav.eval.rollout import DEFAULT_AGENT_STEP_TIMEOUT_S, load_agent_guarded, run_episode
from mjnav.io import write_bytes_atomic
from mjnav.tools.gl import gl_backend
from mjnav.tools.report_data import bench_tier_of, episode_indices, episode_key, failed_records, tier_id
from mjnav.tools.scene import EpisodeRenderer, check_frame_size

DEFAULT_LIMIT = 24
"""Failed episodes rendered at most by default (the page says how many more there are)."""
DEFAULT_SIZE = (480, 480)
"""Width and height of a failure's top view in pixels (the arena is square)."""


def select_failures(document: Mapping, limit: int = DEFAULT_LIMIT) -> list[dict]:
    """Up to ``limit`` failed records, taken in turn from each (tier, agent) in document
    order (so that a cap still shows every agent's failures), returned in document order."""
    if isinstance(limit, bool) or not isinstance(limit, int) or limit < 0:
        raise MjnavError(f"the failure render limit must be an integer >= 0, got {limit!r}")
    groups: dict = collections.OrderedDict()
    for r in failed_records(document):
        groups.setdefault((tier_id(r), r["agent"]), []).append(r)
    chosen, depth = set(), 0
    while len(chosen) < limit and any(depth < len(g) for g in groups.values()):
        for g in groups.values():
            if depth < len(g) and len(chosen) < limit:
                chosen.add(episode_key(g[depth]))
        depth += 1
    return [r for r in failed_records(document) if episode_key(r) in chosen]


def png_bytes(frame) -> bytes:
    """An RGB uint8 image as PNG bytes."""
    buffer = io.BytesIO()
    iio.imwrite(buffer, frame, extension=".png")
    return buffer.getvalue()


def failure_file_name(record: Mapping, episode: int) -> str:
    """``<tier id>_<agent>_ep<NNN>.png``, the agent name made file-safe."""
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in Path(str(record["agent"])).stem) or "agent"
    return f"{tier_id(record)}_{safe}_ep{episode:03d}.png"


def render_failures(document: Mapping, out_dir=None, *, limit: int = DEFAULT_LIMIT, width: int = DEFAULT_SIZE[0],
                    height: int = DEFAULT_SIZE[1], progress: bool = False,
                    step_timeout: Optional[float] = DEFAULT_AGENT_STEP_TIMEOUT_S) -> dict:
    """Replay the failed episodes of ``document`` (at most ``limit``, see
    :func:`select_failures`) and render the end of each from above.

    Returns, by :func:`~mjnav.tools.report_data.episode_key`, a dict: ``png`` (bytes),
    the replay's ``outcome`` and ``steps``, ``matches`` (whether they equal the
    record's) and, with ``out_dir``, ``file`` (the PNG written atomically under
    ``out_dir/failures``); or ``error`` (a one-line reason) when the agent would not
    load or run, or nothing could be rendered. A tqdm bar on stderr if ``progress``.
    ``step_timeout``: seconds an agent call may take (default the bench's; None: no limit).
    """
    check_frame_size(width, height)
    selected = select_failures(document, limit)
    if not selected:
        return {}
    try:
        gl_backend()
    except MjnavError as e:  # nothing can be rendered: each failure says why
        return {episode_key(r): {"error": str(e)} for r in selected}
    groups: dict = collections.OrderedDict()
    for r in selected:
        groups.setdefault((bench_tier_of(document, r), r["agent"]), []).append(r)
    index = episode_indices(document)
    results: dict = {}
    bar = tqdm(total=len(selected), desc="mjnav report", unit="ep", file=sys.stderr, disable=not progress)
    try:
        for (tier, agent), records in groups.items():
            try:
                _render_group(tier, agent, records, width, height, step_timeout, results, bar)
            except MjnavError as e:  # the agent did not load or failed, or no GL: noted, not raised
                left = [r for r in records if episode_key(r) not in results]
                for r in left:
                    results[episode_key(r)] = {"error": str(e)}
                bar.update(len(left))
    finally:
        bar.close()
    if out_dir is not None:
        for r in selected:
            item = results.get(episode_key(r), {})
            if item.get("png"):
                item["file"] = str(write_bytes_atomic(Path(out_dir) / "failures" / failure_file_name(
                    r, index[episode_key(r)]), item["png"], "--report"))
    return results


def _render_group(tier: str, agent: str, records: list, width: int, height: int, step_timeout,
                  results: dict, bar) -> None:
    """Replay one agent's failed episodes on one tier in one environment."""
    policy = load_agent_guarded(agent, tier, step_timeout)
    env = make_env(tier, world_seeds=[int(r["world_seed"]) for r in records],
                   perception=agent_observations(policy, agent))
    state = {"renderer": None, "frame": None}

    def on_step(env, timestep):
        if state["renderer"] is None:
            state["renderer"] = EpisodeRenderer(env, "top", width, height)
        if timestep.last():
            state["frame"] = state["renderer"].frame(timestep, agent)
        else:
            state["renderer"].track(timestep)

    try:
        for r in records:
            key = episode_key(r)
            state["frame"] = None
            try:
                replay = run_episode(env, policy, agent, on_step=on_step, step_timeout=step_timeout)
            except MjnavError as e:
                results[key] = {"error": str(e)}
                bar.update(1)
                if state["renderer"] is None:  # no GL, or the agent failed at once: the rest would too
                    raise
                continue
            if replay.world_seed != r["world_seed"]:
                raise MjnavError(f"the replay ran world seed {replay.world_seed}, expected {r['world_seed']}")
            item = {"outcome": replay.outcome, "steps": replay.steps,
                    "matches": (replay.outcome, replay.steps) == (r["outcome"], r["steps"])}
            if state["frame"] is not None:
                item["png"] = png_bytes(state["frame"])
            else:
                item["error"] = "the episode ended without a final frame"
            results[key] = item
            bar.update(1)
    finally:
        if state["renderer"] is not None:
            state["renderer"].close()
        close = getattr(env, "close", None)
        if close is not None:
            close()
