"""What makes a tier spec buildable: every field checked against its meaning.

``spec_problems`` yields, one at a time, why a spec cannot build a sound world
(each field on its own, then how fields depend on each other), so that
``TierSpec.validate`` fails with the offending field named before MuJoCo or the
world generator sees the spec.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import TYPE_CHECKING, Mapping

from mjnav.sim.terrain_features import FEATURE_COUNTS

if TYPE_CHECKING:  # annotations only: tiers.py imports this module
    from mjnav.sim.tiers import TierSpec

OBSTACLE_TOP = 1.0
"""Height (m) of the obstacles' tops above z = 0: twice ``world.OBSTACLE_HALF_HEIGHT``
(world.py imports this module, so it is repeated here; a test keeps the two equal)."""
MAX_BEAMS = 3600
"""Most LiDAR beams a spec may ask for (0.1 degree apart); each is a MuJoCo rangefinder."""
MAX_MOVER_SAMPLES = 10_000_000
"""Most precomputed mover positions per episode: (max_steps x substeps + 2) x n_moving."""


def _span(lo, hi, above, below) -> str:
    if math.isinf(hi):
        return f"{'>' if above else '>='} {lo:g}"
    return f"in {'(' if above else '['}{lo:g}, {hi:g}{')' if below else ']'}"


def _number(value, name, lo=-math.inf, hi=math.inf, *, integer=False, above=False, below=False):
    """Why ``value`` is not a finite number (an integer for counts) in [lo, hi]
    (``above``/``below``: that end excluded), or None."""
    ok = isinstance(value, numbers.Integral if integer else numbers.Real) and not isinstance(value, bool)
    if not ok or (not integer and not math.isfinite(value)):
        return f"{name} must be {'an integer' if integer else 'a finite number'}, got {value!r}"
    if value < lo or value > hi or (above and value == lo) or (below and value == hi):
        return f"{name} must be {_span(lo, hi, above, below)}, got {value!r}"
    return None


def _pair(value, name, lo=0.0, hi=math.inf):
    """Why ``value`` is not a (min, max) pair of numbers in (lo, hi] with min <= max, or None."""
    if not isinstance(value, tuple) or len(value) != 2:
        return f"{name} must be a pair (min, max), got {value!r}"
    problem = (_number(value[0], f"{name} min", lo, hi, above=True)
               or _number(value[1], f"{name} max", lo, hi, above=True))
    if problem is None and value[0] > value[1]:
        problem = f"{name} must be (min, max) with min <= max, got {value!r}"
    return problem


_FEATURE_PAIRS = ("mesa_height", "mesa_size", "ramp_grade_deg", "ridge_height", "ridge_slope_deg", "step_height",
                  "ditch_depth", "ditch_width", "crater_radius", "crater_depth", "rough_amplitude",
                  "boulder_radius", "boulder_height", "patch_radius")
_FEATURE_PAIR_MAX = {"mesa_height": 0.6, "ridge_height": 0.6, "step_height": 0.6, "ditch_depth": 0.6,
                     "crater_depth": 0.6, "rough_amplitude": 0.6, "boulder_height": 0.6, "ramp_grade_deg": 89.0,
                     "ridge_slope_deg": 89.0}


def _feature_problems(f):
    """Why the terrain features cannot be composed, one message at a time."""
    yield from (_number(getattr(f, c), f"features.{c}", 0, 50, integer=True) for c in FEATURE_COUNTS)
    yield _number(f.boulders_per_field, "features.boulders_per_field", 0, 200, integer=True)
    yield from (_pair(getattr(f, p), f"features.{p}", 0.0, _FEATURE_PAIR_MAX.get(p, 10.0)) for p in _FEATURE_PAIRS)
    yield from (_number(getattr(f, m), f"features.{m}", 0, 5, above=True)
                for m in ("ground_friction", "mud_friction", "ice_friction"))


def spec_problems(s: "TierSpec", component_types: Mapping[str, type]):
    """Why ``s`` cannot build a sound world, one message at a time: each field on its
    own first, then how fields depend on each other (only once every field is sane)."""
    for name, cls in component_types.items():
        if not isinstance(getattr(s, name), cls):
            yield f"{name} must be a {cls.__name__} (override it with a dict of its fields)"
    if not isinstance(s.version, str) or not s.version:
        yield f"version must be a non-empty string, got {s.version!r}"
    r, a, w, lidar = s.robot, s.actions, s.reward, s.lidar
    yield from filter(None, [
        *(_number(getattr(r, f), f"robot.{f}", 0, hi, above=True) for f, hi in (
            ("wheel_radius", 1), ("wheelbase", 5), ("max_linear_speed", 20), ("max_angular_speed", 50),
            ("footprint_radius", 5))),
        _number(a.forward_speed, "actions.forward_speed", 0, above=True),
        _number(a.turn_rate, "actions.turn_rate", 0, above=True),
        *(_number(getattr(w, f.name), f"reward.{f.name}") for f in dataclasses.fields(w)),
        _number(w.progress_epsilon, "reward.progress_epsilon", 0),
        _number(lidar.beams, "lidar.beams", 8, MAX_BEAMS, integer=True),  # at least one per sector
        _number(lidar.max_range, "lidar.max_range", 0, 100, above=True),
        _number(lidar.quantum, "lidar.quantum", 0, above=True),
        _number(lidar.mount_height, "lidar.mount_height", 0, 2, above=True),
        _number(lidar.noise_std, "lidar.noise_std", 0, 10),
        _number(lidar.dropout, "lidar.dropout", 0, 1, below=True),
        None if isinstance(lidar.sees_terrain, bool) else "lidar.sees_terrain must be true or false",
        _number(s.terrain_amplitude, "terrain_amplitude", 0),
        *(_number(getattr(s, f), f, 0, hi, integer=True) for f, hi in (
            ("terrain_bumps", 1000), ("n_static", math.inf), ("n_moving", math.inf), ("n_debris_patches", 100),
            ("rocks_per_patch", 500), ("n_passages", 20), ("n_chicanes", 20))),
        *(_pair(getattr(s, f), f) for f in ("terrain_bump_scale", "static_size", "moving_speed", "moving_radius",
                                            "rock_size", "goal_distance")),
        _number(s.passage_gap, "passage_gap", 0, above=True),
        # Passage walls are up to 6 m long and kept 1 m from the arena walls (world.py).
        _number(s.arena_size, "arena_size", 10, 200),
        _number(s.map_cell, "map_cell", 0, above=True),
        _number(s.max_steps, "max_steps", 1, 100_000, integer=True),
        _number(s.control_dt, "control_dt", 0, 1, above=True),
        _number(s.physics_dt, "physics_dt", 0, above=True),
        _number(s.goal_radius, "goal_radius", 0, above=True),
        _number(s.tip_limit_deg, "tip_limit_deg", 0, 180, above=True),
        _number(s.stuck_time_s, "stuck_time_s", 0, 3600),
        _number(s.stuck_distance, "stuck_distance", 0, 10, above=True),
        None if isinstance(s.flat_terrain, bool) else "flat_terrain must be true or false",
        *_feature_problems(s.features),
    ])
    scan_plane = r.wheel_radius + lidar.mount_height  # above the ground the robot stands on
    cells, substeps = s.arena_size / s.map_cell, s.control_dt / s.physics_dt
    max_obstacles = int(s.arena_size ** 2 // 4)  # one per 4 m2: static ones are placed 1.1 m apart
    max_goal = (s.arena_size - 2.0) * math.sqrt(2)  # the diagonal, less the walls and spawn clearance
    checks = [
        (s.passage_gap > 2 * r.footprint_radius,
         f"passage_gap must exceed the inflated robot width {2 * r.footprint_radius:g} m"),
        (s.passage_gap <= 3.0, f"passage_gap must be at most 3 m (walls are 3.5 to 6 m long), got {s.passage_gap!r}"),
        (r.footprint_radius >= r.wheelbase / 2,
         f"robot.footprint_radius must cover the wheels: at least wheelbase / 2 = {r.wheelbase / 2:g} m"),
        (a.forward_speed <= r.max_linear_speed,
         "actions.forward_speed must not exceed robot.max_linear_speed (the robot would clip it)"),
        (a.turn_rate <= r.max_angular_speed,
         "actions.turn_rate must not exceed robot.max_angular_speed (the robot would clip it)"),
        (lidar.quantum <= lidar.max_range, "lidar.quantum must not exceed lidar.max_range"),
        (s.terrain_range[1] + scan_plane < OBSTACLE_TOP,
         f"terrain_amplitude plus the tallest terrain feature must be below {OBSTACLE_TOP - scan_plane:.2f} m, "
         f"got {s.terrain_range[1]:g} m: on the highest ground the LiDAR plane ({scan_plane:g} m up) would "
         f"pass over the {OBSTACLE_TOP:g} m tall obstacles"),
        (s.rock_size[1] < scan_plane,
         f"rock_size max must be below the LiDAR plane, {scan_plane:g} m (the LiDAR does not see rocks)"),
        (s.terrain_bump_scale[1] <= s.arena_size, "terrain_bump_scale max must not exceed arena_size"),
        *((getattr(s, f)[1] <= s.arena_size / 8, f"{f} max must be at most arena_size / 8 = {s.arena_size / 8:g} m")
          for f in ("static_size", "moving_radius")),
        *((getattr(s, f) <= max_obstacles, f"{f} must be at most {max_obstacles} in a {s.arena_size:g} m arena "
           f"(one per 4 m2), got {getattr(s, f)}") for f in ("n_static", "n_moving")),
        (s.n_debris_patches * s.rocks_per_patch <= 2000, "n_debris_patches x rocks_per_patch must be at most 2000"),
        (s.goal_distance[0] <= max_goal, f"goal_distance min must be at most {max_goal:.1f} m here"),
        (s.goal_radius < s.goal_distance[0], "goal_radius must be below goal_distance min (or episodes start there)"),
        (s.map_cell <= r.footprint_radius, "map_cell must be at most robot.footprint_radius (the planners' map "
                                           "would close gaps the robot fits through)"),
        (abs(cells - round(cells)) <= 1e-6 * cells, "arena_size must be a whole multiple of map_cell"),
        (round(cells) <= 2000, f"arena_size / map_cell must be at most 2000 cells a side, got {cells:g}"),
        (s.physics_dt <= s.control_dt, "need physics_dt <= control_dt"),
        (abs(substeps - round(substeps)) < 1e-6, "control_dt must be a whole multiple of physics_dt"),
        (round(substeps) <= 1000, f"control_dt / physics_dt must be at most 1000 physics steps, got {substeps:g}"),
        (s.moving_speed[1] * s.physics_dt < s.moving_radius[0],
         "moving_speed max x physics_dt must be below moving_radius min (a mover would jump through the "
         "robot between physics steps)"),
        ((s.max_steps * round(substeps) + 2) * s.n_moving <= MAX_MOVER_SAMPLES,
         f"max_steps x physics steps per control step x n_moving must be at most {MAX_MOVER_SAMPLES:,} "
         "precomputed mover positions per episode"),
    ]
    yield from (message for ok, message in checks if not ok)
