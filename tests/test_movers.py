"""The ``movers`` block: moving obstacles found in the LiDAR against the static map (A*'s
test) and tracked from step to step."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mjnav
from mjnav.sim.geometry import beam_angles
from mjnav.sim.planning import build_static_map
from mjnav.sim.tiers import get_tier
from mjnav.tasks.movers import MOVER_FIELDS, MOVER_SLOTS, MOVERS_SIZE, MoverTracker
from mjnav.tasks.perception import Perception
from mjnav.tasks.spaces import FORWARD, LEFT

SPEC = get_tier("low-v1")
RANGE = SPEC.lidar.max_range
DT = SPEC.control_dt
WALL = (0.0, 3.0, 0.0, 2.0, 0.1)
"""A static wall (x, y, yaw, half_x, half_y) in the map: 3 m to the robot's left at yaw 0."""
STATIC_MAP = build_static_map([WALL], [], arena_half=10.0, cell_size=0.05)


def _scan(x, y, yaw, circles, walls=(WALL,)):
    """Ranges from (x, y, yaw) to circles (cx, cy, r) and axis-aligned walls, quantised as the LiDAR is."""
    a = beam_angles(SPEC.lidar.beams) + yaw
    dx, dy = np.cos(a), np.sin(a)
    ranges = np.full(a.size, RANGE)
    for cx, cy, r in circles:
        ox, oy = x - cx, y - cy
        b = ox * dx + oy * dy
        disc = b * b - (ox * ox + oy * oy - r * r)
        t = -b - np.sqrt(np.maximum(disc, 0.0))
        ranges = np.where((disc > 0) & (t > 0), np.minimum(ranges, t), ranges)
    for wx, wy, _yaw, hx, hy in walls:  # the wall's face nearest the robot, y = wy - hy
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (wy - hy - y) / dy
        px = x + t * dx
        ranges = np.where((t > 0) & (np.abs(px - wx) <= hx), np.minimum(ranges, t), ranges)
    return (np.floor(ranges / SPEC.lidar.quantum) * SPEC.lidar.quantum).astype(np.float32)


def _slots(block):
    return np.asarray(block).reshape(MOVER_SLOTS, MOVER_FIELDS)


def test_a_mover_reads_where_it_is_and_its_velocity_while_the_robot_drives_and_turns():
    tracker = MoverTracker(SPEC.lidar.beams, RANGE, DT)
    tracker.reset(STATIC_MAP)
    velocity = np.array([-0.4, 0.3])  # m/s
    for k in range(12):
        robot = (0.05 * k, 0.0, 0.1 * k)  # driving at 0.5 m/s and turning
        mover = np.array([3.0, -1.0]) + velocity * DT * k
        block = _slots(tracker.update(_scan(*robot, [(*mover, 0.25)]), *robot))
        assert block[0, 0] == 1.0 and not block[1:].any(), k  # one track; the wall is static
        x, y, yaw = robot
        c, s = math.cos(yaw), math.sin(yaw)
        rel = mover - (x, y)
        assert block[0, 1] * RANGE == pytest.approx(c * rel[0] + s * rel[1], abs=0.06)
        assert block[0, 2] * RANGE == pytest.approx(-s * rel[0] + c * rel[1], abs=0.06)
        if k == 0:
            assert not block[0, 3:].any()  # a new track has no velocity yet
        if k >= 6:  # a full history: the ground velocity in the heading frame
            assert block[0, 3] == pytest.approx(c * velocity[0] + s * velocity[1], abs=0.06)
            assert block[0, 4] == pytest.approx(-s * velocity[0] + c * velocity[1], abs=0.06)


def test_still_objects_read_still_and_the_nearest_comes_first():
    tracker = MoverTracker(SPEC.lidar.beams, RANGE, DT)
    tracker.reset(STATIC_MAP)
    circles = [(4.0, -2.0, 0.3), (-1.5, 0.5, 0.2), (2.0, -3.5, 0.25), (-4.0, -4.0, 0.25)]
    for k in range(8):
        robot = (0.0, 0.0, -0.15 * k)
        block = _slots(tracker.update(_scan(*robot, circles), *robot))
    assert block[:, 0].tolist() == [1.0, 1.0, 1.0]  # three slots for four objects
    distances = np.hypot(block[:, 1], block[:, 2]) * RANGE
    assert distances == pytest.approx([math.hypot(-1.5, 0.5) + 0.0, math.hypot(2.0, -3.5), math.hypot(4.0, -2.0)],
                                      abs=0.08)
    assert np.abs(block[:, 3:]).max() < 0.06  # turning on the spot: still objects read still (the 5 cm quantum)


def test_a_wide_cluster_is_not_a_mover_and_a_reset_forgets_the_tracks():
    tracker = MoverTracker(SPEC.lidar.beams, RANGE, DT)
    tracker.reset(build_static_map([], [], arena_half=10.0, cell_size=0.05))  # the wall is not in this map
    assert not tracker.update(_scan(0.0, 0.0, 0.0, []), 0.0, 0.0, 0.0).any()  # 4 m of wall: too wide
    tracker.update(_scan(0.0, 0.0, 0.0, [(1.0, -1.0, 0.25)]), 0.0, 0.0, 0.0)
    moved = _slots(tracker.update(_scan(0.0, 0.0, 0.0, [(1.05, -1.0, 0.25)]), 0.0, 0.0, 0.0))
    assert moved[0, 3] > 0.2  # 0.05 m in one step
    tracker.reset(STATIC_MAP)
    fresh = _slots(tracker.update(_scan(0.0, 0.0, 0.0, [(1.1, -1.0, 0.25)]), 0.0, 0.0, 0.0))
    assert fresh[0, 0] == 1.0 and not fresh[0, 3:].any()


def test_on_a_real_tier_every_track_is_a_true_mover():
    env = mjnav.make_env("high-v1", seed=3, perception=("movers",), max_steps=120)
    blocks = Perception(env.task.spec, ("movers",))
    assert blocks.shapes["movers"] == (MOVERS_SIZE,) and blocks.bounds["movers"] == (-1.0, 1.0)
    rng = np.random.default_rng(0)
    errors, speed_errors = [], []
    for _episode in range(2):
        ts = env.reset()
        task = env.task
        for _ in range(100):
            ts = env.step(int(rng.choice([FORWARD, FORWARD, LEFT, 2, 3])))
            if ts.last():
                break
            # The movers' true positions (privileged, read here only to check the block).
            now = task._mover_traj[task._substep][:, :2]
            before = task._mover_traj[task._substep - SPEC.n_substeps][:, :2]
            true_velocity = (now - before) / DT
            x, y, yaw = ts.observation["pose"]
            c, s = math.cos(yaw), math.sin(yaw)
            for present, ahead, left, v_ahead, v_left in _slots(ts.observation["movers"]):
                if not present:
                    continue
                ahead, left = ahead * RANGE, left * RANGE
                point = np.array([x + c * ahead - s * left, y + s * ahead + c * left])
                d = np.hypot(*(now - point).T)
                j = int(np.argmin(d))
                errors.append(d[j])
                if v_ahead or v_left:
                    speed_errors.append(math.hypot(c * v_ahead - s * v_left - true_velocity[j, 0],
                                                   s * v_ahead + c * v_left - true_velocity[j, 1]))
    errors, speed_errors = np.array(errors), np.array(speed_errors)
    assert len(errors) > 100
    assert errors.max() < 0.5 and np.median(errors) < 0.08  # every track lies on a true mover
    assert np.median(speed_errors) < 0.12  # m/s


def test_the_block_is_the_same_bit_for_bit_from_the_same_seed():
    def run():
        env = mjnav.make_env("high-v1", seed=11, perception=("movers", "scan_pooled"), max_steps=30)
        out = [env.reset().observation["movers"].copy()]
        for action in [FORWARD] * 6 + [LEFT] * 4 + [FORWARD] * 6:
            out.append(env.step(action).observation["movers"].copy())
        return np.stack(out)

    first, second = run(), run()
    assert first.tobytes() == second.tobytes()
    assert first[:, 0].any()


def _walked_centres(scan, x, y, yaw, static_map):
    """Cluster centres found by walking each cluster beam by beam: the first form of
    ``MoverTracker.detect``, kept here as the reference its vectorised form must match bit for bit."""
    scan = np.asarray(scan, np.float64)
    hit = scan < RANGE - 1e-6
    a = beam_angles(scan.size) + yaw
    px, py = x + scan * np.cos(a), y + scan * np.sin(a)
    rows, cols = static_map.world_to_cells(np.stack([px, py], axis=-1))
    moving = hit & (static_map.clearance[rows, cols] > 0.2)
    idx = np.flatnonzero(moving)
    n = scan.size
    step = np.hypot(np.roll(px, -1) - px, np.roll(py, -1) - py)
    joined = moving & np.roll(moving, -1) & (step <= 0.3)
    starts = [int(i) for i in idx if not joined[(i - 1) % n]] or [int(i) for i in idx[:1]]
    centres = []
    for s in starts:
        members, i = [s], s
        while joined[i] and (i + 1) % n != s:
            i = (i + 1) % n
            members.append(i)
        cx, cy = px[members], py[members]
        if math.hypot(cx[-1] - cx[0], cy[-1] - cy[0]) > 1.0:
            continue
        mx, my = float(cx.mean()), float(cy.mean())
        d = math.hypot(mx - x, my - y)
        if d > 1e-9:
            mx += 0.2 * (mx - x) / d
            my += 0.2 * (my - y) / d
        centres.append((mx, my))
    return np.array(centres, np.float64).reshape(-1, 2)


@pytest.mark.parametrize("case", range(40))
def test_the_clusters_match_the_beam_by_beam_walk_bit_for_bit(case):
    """Random scans of blobs (some across the wrap from the last beam to the first), walls,
    misses and a full ring: the vectorised clustering gives the walk's centres exactly."""
    rng = np.random.default_rng(case)
    beams = SPEC.lidar.beams
    empty = build_static_map([], [], arena_half=10.0, cell_size=0.05)
    if case == 0:  # a ring of hits all round the robot, nothing static: one cluster
        scan, static_map = np.full(beams, 3.0, np.float32), empty
    else:
        scan = np.full(beams, RANGE, np.float32)
        for _blob in range(rng.integers(0, 9)):
            start, width = int(rng.integers(0, beams)), int(rng.integers(1, 40))
            span = (start + np.arange(width)) % beams
            scan[span] = np.round(rng.uniform(0.3, 5.8) + rng.normal(0.0, 0.05 * rng.integers(0, 4), width), 2)
        scan = np.clip(scan, 0.1, RANGE).astype(np.float32)
        static_map = STATIC_MAP if case % 2 else empty
    pose = (float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)), float(rng.uniform(-math.pi, math.pi)))
    tracker = MoverTracker(beams, RANGE, DT)
    tracker.reset(static_map)
    got = tracker.detect(scan, *pose)
    want = _walked_centres(scan, *pose, static_map)
    assert got.shape == want.shape and got.tobytes() == want.tobytes()
    if case == 0:
        assert got.shape == (1, 2)
