"""Frozen tier specifications: every number that defines a benchmark world.

A tier is data, not a subclass. Each published tier carries a version string;
a published version is never changed in place (bump it instead), because the
held-out evaluation sets fingerprint the worlds these numbers generate.

Numbers taken from the paper (``shared/reference/paper.txt``) cite it; the rest
are mjnav's own choices and say so.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field
from typing import Any, Mapping

from mjnav.errors import MjnavError


@dataclass(frozen=True)
class RobotSpec:
    """Differential-drive robot geometry and limits."""

    wheel_radius: float = 0.08
    """Wheel radius in m (paper Sec. 3)."""
    wheelbase: float = 0.42
    """Distance between the two drive wheels in m (paper Sec. 3)."""
    max_linear_speed: float = 1.2
    """|v| limit in m/s (paper Sec. 3)."""
    max_angular_speed: float = 1.5
    """|w| limit in rad/s (paper Sec. 3)."""
    footprint_radius: float = 0.3
    """Radius (m) the planners inflate obstacles by: half the 0.46 m track plus margin
    (mjnav choice)."""


@dataclass(frozen=True)
class ActionSpec:
    """The paper's four discrete actions as body twists (v m/s, w rad/s), Sec. 3."""

    forward_speed: float = 1.0
    """Action 0: forward at 1.0 m/s (paper Sec. 3)."""
    turn_rate: float = 1.2
    """Actions 1/2: turn left/right at +/-1.2 rad/s (paper Sec. 3)."""

    def twists(self) -> tuple[tuple[float, float], ...]:
        """(v, w) per action index: 0 forward, 1 left, 2 right, 3 stop."""
        return (
            (self.forward_speed, 0.0),
            (0.0, self.turn_rate),
            (0.0, -self.turn_rate),
            (0.0, 0.0),
        )


@dataclass(frozen=True)
class RewardSpec:
    """Reward terms of paper Eq. 1; the reward is their sum."""

    goal: float = 100.0
    """Reaching the goal (paper Sec. 3)."""
    collision: float = -120.0
    """Touching an obstacle or wall (paper Sec. 3)."""
    time: float = -0.5
    """Every step (paper Sec. 3)."""
    progress: float = 2.0
    """A step that reduced the goal distance (paper Sec. 3)."""
    progress_epsilon: float = 1e-3
    """Minimum distance reduction (m) that counts as progress, so that resting jitter
    does not (mjnav choice)."""
    turn_reversal: float = -10.0
    """A turn that reverses the previous step's turn (paper Sec. 3: 'repeating turning')."""
    tipover: float = -120.0
    """Rolling or pitching past the limit; the paper is silent, mjnav charges a
    collision's penalty so tipping is never cheaper than crashing (mjnav choice)."""


@dataclass(frozen=True)
class LidarSpec:
    """Planar 360-degree LiDAR built from MuJoCo rangefinders."""

    beams: int = 360
    """Number of beams, evenly spaced counter-clockwise from straight ahead."""
    max_range: float = 6.0
    """Range in m; 'no hit' reads as this value (paper Sec. 3)."""
    quantum: float = 0.05
    """Readings are rounded to multiples of this, in m (paper Sec. 3)."""
    mount_height: float = 0.22
    """Height of the scan plane above the chassis origin (axle), in m. With the axle
    at 0.08 m the plane sits 0.30 m above flat ground (mjnav choice)."""
    noise_std: float = 0.0
    """Gaussian range noise in m, off by default; seeded per episode."""
    dropout: float = 0.0
    """Probability that a beam reads max_range, off by default; seeded per episode."""
    sees_terrain: bool = False
    """Whether beams hit the terrain heightfield. Off by default: ground returns are
    removed (see README, 'LiDAR'), which also avoids MuJoCo's ~110 us per-ray
    heightfield test (FACTS.md)."""


@dataclass(frozen=True)
class TierSpec:
    """One complexity tier. Every field is overridable through ``make_env``."""

    name: str
    version: str
    terrain_amplitude: float
    """Peak-to-trough height of the rolling terrain, m."""
    terrain_bumps: int
    """Number of Gaussian hills/hollows summed into the terrain."""
    terrain_bump_scale: tuple[float, float]
    """Range of the hills' standard deviation, m."""
    n_static: int
    """Static obstacles (boxes and cylinders); paper medium setting: about 15 (Sec. 3)."""
    static_size: tuple[float, float]
    """Range of static obstacle half-extent / radius, m."""
    n_moving: int
    """Moving (mocap) obstacles; paper medium setting: about 10 (Sec. 3)."""
    moving_speed: tuple[float, float]
    """Speed range of moving obstacles, m/s; paper: 0.2-0.8 (Sec. 3)."""
    moving_radius: tuple[float, float]
    """Radius range of the moving cylinders, m."""
    n_debris_patches: int
    """Debris-filled areas (paper Sec. 3: 'debris-filled areas')."""
    rocks_per_patch: int
    """Rocks in each debris patch."""
    rock_size: tuple[float, float]
    """Rock radius range, m; the 0.08 m wheels drive over them."""
    n_passages: int
    """Walls with one gap (paper Sec. 3: 'small roads')."""
    n_chicanes: int
    """Pairs of offset gap-walls that force an S-bend (paper Sec. 3: 'winding path')."""
    passage_gap: float
    """Gap width, m: a little wider than the 0.46 m robot."""
    goal_distance: tuple[float, float] = (8.0, 18.0)
    """Euclidean start-goal distance range, m (paper Sec. 3)."""
    arena_size: float = 20.0
    """Side of the square arena, m (paper Sec. 3, Table 1)."""
    map_cell: float = 0.1
    """Cell size of the static map and heightfield, m."""
    max_steps: int = 500
    """Episode step limit (paper Table 1)."""
    control_dt: float = 0.1
    """Control period, s."""
    physics_dt: float = 0.01
    """Physics timestep, s (see README, 'Physics')."""
    goal_radius: float = 0.3
    """Success when the chassis centre is within this planar distance of the goal, m."""
    tip_limit_deg: float = 60.0
    """Roll or pitch beyond this ends the episode, degrees."""
    robot: RobotSpec = field(default_factory=RobotSpec)
    actions: ActionSpec = field(default_factory=ActionSpec)
    reward: RewardSpec = field(default_factory=RewardSpec)
    lidar: LidarSpec = field(default_factory=LidarSpec)

    @property
    def n_substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(self.control_dt / self.physics_dt))

    @property
    def tip_limit(self) -> float:
        """Tip limit in radians."""
        return math.radians(self.tip_limit_deg)

    @property
    def arena_half(self) -> float:
        """Half the arena side, m."""
        return self.arena_size / 2.0

    @property
    def id(self) -> str:
        """Versioned id, e.g. ``medium-v1``."""
        return f"{self.name}-{self.version}"

    def validate(self) -> "TierSpec":
        """Raise MjnavError, naming the field, on a value that cannot build a sound world
        (before MuJoCo or the world generator sees it); return the spec otherwise."""
        problem = next(_problems(self), None)
        if problem is not None:
            raise MjnavError(f"invalid tier spec {self.name!r}: {problem}")
        return self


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


def _problems(s: TierSpec):
    """Why ``s`` cannot build a sound world, one message at a time: each field on its
    own first, then how fields depend on each other (only once every field is sane)."""
    for name, cls in (("robot", RobotSpec), ("actions", ActionSpec), ("reward", RewardSpec), ("lidar", LidarSpec)):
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
        (s.terrain_amplitude + scan_plane < OBSTACLE_TOP,
         f"terrain_amplitude must be below {OBSTACLE_TOP - scan_plane:.2f} m: on the highest ground the "
         f"LiDAR plane ({scan_plane:g} m up) would pass over the {OBSTACLE_TOP:g} m tall obstacles"),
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


TIERS: Mapping[str, TierSpec] = {
    # Milder than the paper's setting: gentle terrain, fewer and slower-moving obstacles.
    "low": TierSpec(
        name="low", version="v1",
        terrain_amplitude=0.06, terrain_bumps=10, terrain_bump_scale=(1.5, 3.0),
        n_static=8, static_size=(0.2, 0.45),
        n_moving=5, moving_speed=(0.2, 0.8), moving_radius=(0.2, 0.3),
        n_debris_patches=1, rocks_per_patch=10, rock_size=(0.02, 0.035),
        n_passages=1, n_chicanes=0, passage_gap=0.9,
    ),
    # The paper's Table 2 setting: 15 static and 10 moving obstacles at 0.2-0.8 m/s (Sec. 3).
    "medium": TierSpec(
        name="medium", version="v1",
        terrain_amplitude=0.12, terrain_bumps=16, terrain_bump_scale=(1.0, 2.5),
        n_static=15, static_size=(0.2, 0.5),
        n_moving=10, moving_speed=(0.2, 0.8), moving_radius=(0.2, 0.3),
        n_debris_patches=2, rocks_per_patch=12, rock_size=(0.02, 0.04),
        n_passages=2, n_chicanes=1, passage_gap=0.85,
    ),
    # Harsher: rougher terrain, more debris, more passages and obstacles.
    "high": TierSpec(
        name="high", version="v1",
        terrain_amplitude=0.18, terrain_bumps=24, terrain_bump_scale=(0.8, 2.0),
        n_static=20, static_size=(0.25, 0.55),
        n_moving=14, moving_speed=(0.2, 0.8), moving_radius=(0.2, 0.3),
        n_debris_patches=4, rocks_per_patch=14, rock_size=(0.02, 0.045),
        n_passages=3, n_chicanes=2, passage_gap=0.8,
    ),
}


def _override_field(value: Any, field_name: str, new: Any) -> Any:
    current = getattr(value, field_name)
    if dataclasses.is_dataclass(current) and isinstance(new, Mapping):
        return apply_overrides(current, new)
    if isinstance(current, tuple) and not isinstance(new, (tuple, list)):
        raise MjnavError(f"override {field_name!r} needs a pair (min, max), got {new!r}")
    if isinstance(current, tuple):
        new = tuple(new)
    elif isinstance(current, bool):
        if not isinstance(new, bool):
            raise MjnavError(f"override {field_name!r} needs true/false, got {new!r}")
    elif isinstance(current, (int, float)) and not isinstance(new, bool):
        if not isinstance(new, (int, float)):
            raise MjnavError(f"override {field_name!r} needs a number, got {new!r}")
        if isinstance(current, int) and not isinstance(current, bool):
            if isinstance(new, float) and not (math.isfinite(new) and new.is_integer()):
                raise MjnavError(f"override {field_name!r} needs an integer, got {new!r}")
            new = int(new)
        elif abs(new) > 1e300:
            huge = new if isinstance(new, float) else "a huge integer"
            raise MjnavError(f"override {field_name!r} needs a finite number, got {huge}")
        else:
            new = float(new)
    return new


def apply_overrides(spec: Any, overrides: Mapping[str, Any]) -> Any:
    """Return a copy of a spec dataclass with ``overrides`` applied.

    Nested specs take dicts (``lidar={"beams": 36}``). Unknown names raise an
    MjnavError that lists the valid ones.
    """
    valid = {f.name for f in dataclasses.fields(spec)} - {"name"}
    changes = {}
    for key, new in overrides.items():
        if key not in valid:
            raise MjnavError(
                f"unknown override {key!r} for {type(spec).__name__}; valid: {', '.join(sorted(valid))}")
        changes[key] = _override_field(spec, key, new)
    return dataclasses.replace(spec, **changes)


def get_tier(tier: "str | TierSpec", **overrides: Any) -> TierSpec:
    """Look up a tier by name (or take a spec) and apply overrides, validated."""
    if isinstance(tier, TierSpec):
        spec = tier
    else:
        if tier not in TIERS:
            raise MjnavError(f"unknown tier {tier!r}; valid tiers: {', '.join(TIERS)}")
        spec = TIERS[tier]
    if overrides:
        spec = apply_overrides(spec, overrides)
    return spec.validate()
