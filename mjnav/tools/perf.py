"""Speed of the environment against raw physics, measured in one run."""

from __future__ import annotations

import time

import mujoco
import numpy as np

from mjnav.envs.dm import make_env

# A fixed action pattern: mostly forward with turns, so the robot meets terrain,
# debris and obstacles like a navigating agent would.
ACTION_PATTERN = (0, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 3)


def measure_env_speed(tier: str = "high", steps: int = 2000, seed: int = 0, beams: int | None = None) -> dict:
    """Control steps/s through the dm_env API vs raw ``mj_step`` on the same model.

    Resets are timed separately (``reset_ms``) and not counted in the step rate.

    The physics-only loop runs the same compiled model for the same number of
    substeps per control step, sensors disabled, no task logic. Both loops run in
    this call, alternating in blocks of 10 control steps. The rates come from the
    median block time of each loop, so a burst of load from another process on a
    shared machine, which lands on a few blocks, does not move them; the ratio of
    the totals and the spread of the per-block ratios are reported beside it.
    """
    overrides = {} if beams is None else {"lidar": {"beams": beams}}
    env = make_env(tier, seed=seed, **overrides)
    spec = env.task.spec
    env.reset()
    model, data = env.physics.model.ptr, env.physics.data.ptr
    n_sub = spec.n_substeps
    raw = mujoco.MjData(model)
    resets = []

    def run_env(n):
        # Step time and reset time are timed apart: a reset generates a new world
        # (tens of ms, reported as reset_ms) and would otherwise swamp the step cost
        # whenever the fixed pattern crashes early.
        stepping = 0.0
        for i in range(n):
            t0 = time.perf_counter()
            ts = env.step(ACTION_PATTERN[i % len(ACTION_PATTERN)])
            stepping += time.perf_counter() - t0
            if ts.last():
                t0 = time.perf_counter()
                env.reset()
                resets.append(time.perf_counter() - t0)
        return stepping

    def run_physics(n):
        # The env's current state (robot pose, movers) restarted from rest each
        # block, so the raw loop drives the same kind of motion (forward wheels) the
        # env does, without resets. One MjData for all blocks: no allocation.
        mujoco.mj_resetData(model, raw)
        raw.qpos[:] = data.qpos
        raw.mocap_pos[:] = data.mocap_pos
        mujoco.mj_forward(model, raw)
        raw.ctrl[:] = 12.5
        t0 = time.perf_counter()
        for _ in range(n):
            mujoco.mj_step(model, raw, n_sub)
        return time.perf_counter() - t0

    run_env(50)
    run_physics(10)
    block = 10
    env_blocks, phys_blocks = [], []  # seconds per control step, one entry per block
    t_env = t_phys = 0.0
    done = 0
    while done < steps:
        n = min(block, steps - done)
        te, tp = run_env(n), run_physics(n)
        t_env, t_phys = t_env + te, t_phys + tp
        env_blocks.append(te / n)
        phys_blocks.append(tp / n)
        done += n
    env_blocks, phys_blocks = np.array(env_blocks), np.array(phys_blocks)
    env_rate = 1.0 / float(np.median(env_blocks))
    phys_rate = 1.0 / float(np.median(phys_blocks))
    block_ratios = phys_blocks / env_blocks
    return {
        "tier": spec.id,
        "beams": spec.lidar.beams,
        "control_steps": steps,
        "substeps_per_control_step": n_sub,
        "block_steps": block,
        "env_control_steps_per_s": env_rate,
        "physics_only_control_steps_per_s": phys_rate,
        "ratio": env_rate / phys_rate,
        "ratio_of_totals": t_phys / t_env,
        "block_ratio_p10": float(np.percentile(block_ratios, 10)),
        "block_ratio_p90": float(np.percentile(block_ratios, 90)),
        "resets": len(resets),
        "reset_ms": 1000 * float(np.mean(resets)) if resets else None,
        "mujoco_version": mujoco.__version__,
    }
