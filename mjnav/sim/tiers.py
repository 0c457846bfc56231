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
from dataclasses import dataclass, field
from typing import Any, Mapping

from mjnav.errors import MjnavError
from mjnav.sim.spec_checks import spec_problems
from mjnav.sim.terrain_features import TerrainFeatures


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
    stuck: float = -120.0
    """Making no progress for ``TierSpec.stuck_time_s`` (v2 tiers); charged like a
    collision so that getting stuck is never cheaper than crashing (mjnav choice)."""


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
    stuck_time_s: float = 0.0
    """An episode ends as ``stuck`` when the robot has stayed within ``stuck_distance`` of
    one point for this many seconds (wedged, spinning its wheels or dithering on the
    spot); 0 turns the check off (the v1 tiers)."""
    stuck_distance: float = 0.25
    """Planar displacement (m) below which the robot counts as making no progress."""
    flat_terrain: bool = False
    """Draw the world as usual but flatten its terrain: zero heights, ordinary ground
    friction everywhere (the terrain-versus-flat comparison; never a published tier)."""
    features: TerrainFeatures = field(default_factory=TerrainFeatures)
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
    def terrain_range(self) -> tuple[float, float]:
        """(floor, ceiling): the lowest and highest terrain height (m) a world of the
        tier can have. The heightfield geom sits at the floor and spans up to the
        ceiling; v1 tiers span [0, terrain_amplitude]."""
        f = self.features
        if not f.any:
            return 0.0, max(self.terrain_amplitude, 1e-3)
        depth = max(f.ditch_depth[1] if f.ditches else 0.0, f.crater_depth[1] if f.craters else 0.0)
        rise = max(f.mesa_height[1] if f.mesas else 0.0, f.ridge_height[1] if f.ridges else 0.0,
                   f.step_height[1] if f.steps else 0.0, f.boulder_height[1] if f.boulder_fields else 0.0,
                   f.rough_amplitude[1] if f.rough_patches else 0.0)
        return -(depth + 0.02), self.terrain_amplitude + rise

    @property
    def id(self) -> str:
        """Versioned id, e.g. ``medium-v1``."""
        return f"{self.name}-{self.version}"

    def validate(self) -> "TierSpec":
        """Raise MjnavError, naming the field, on a value that cannot build a sound world
        (before MuJoCo or the world generator sees it); return the spec otherwise."""
        components = {"robot": RobotSpec, "actions": ActionSpec, "reward": RewardSpec, "lidar": LidarSpec,
                      "features": TerrainFeatures}
        problem = next(spec_problems(self, components), None)
        if problem is not None:
            raise MjnavError(f"invalid tier spec {self.name!r}: {problem}")
        return self


_V1: Mapping[str, TierSpec] = {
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




def _v2(v1: TierSpec, **features) -> TierSpec:
    # v2 keeps v1's obstacles, movers, passages and goal distances and adds terrain
    # features, surfaces and the stuck ending (issue 12).
    return dataclasses.replace(v1, version="v2", stuck_time_s=10.0, features=TerrainFeatures(**features))


_V2: Mapping[str, TierSpec] = {
    "low": _v2(_V1["low"], mesas=1, ridges=1, steps=2, ditches=1, craters=1, rough_patches=1,
               boulder_fields=1, mud_patches=1, ice_patches=1),
    "medium": _v2(_V1["medium"], mesas=2, ridges=2, steps=3, ditches=2, craters=2, rough_patches=2,
                  boulder_fields=2, mud_patches=2, ice_patches=1),
    "high": _v2(_V1["high"], mesas=3, ridges=3, steps=4, ditches=3, craters=3, rough_patches=3,
                boulder_fields=3, mud_patches=2, ice_patches=2),
}

TIER_VERSIONS: Mapping[str, Mapping[str, TierSpec]] = {
    name: {"v1": _V1[name], "v2": _V2[name]} for name in _V1}
"""Every published version of every tier: ``TIER_VERSIONS["high"]["v1"]``."""
LATEST_VERSION = "v2"
"""The version a bare tier name means."""
TIERS: Mapping[str, TierSpec] = {name: versions[LATEST_VERSION] for name, versions in TIER_VERSIONS.items()}
"""The newest version of each tier, by name (``low``, ``medium``, ``high``)."""
TIER_IDS: tuple[str, ...] = tuple(spec.id for versions in TIER_VERSIONS.values() for spec in versions.values())
"""Every published tier id, e.g. ``low-v1``, ``low-v2``."""


def tier_names(version: str | None = None) -> list[str]:
    """The ids of one version's tiers (default: the bare names of the newest)."""
    if version is None:
        return list(TIERS)
    return [f"{name}-{version}" for name in TIER_VERSIONS]


def resolve_tier(tier: str) -> TierSpec:
    """A tier by name (its newest version) or by id (``high-v1``); MjnavError otherwise."""
    if isinstance(tier, str):
        if tier in TIERS:
            return TIERS[tier]
        name, _, version = tier.rpartition("-")
        if name in TIER_VERSIONS and version in TIER_VERSIONS[name]:
            return TIER_VERSIONS[name][version]
    raise MjnavError(f"unknown tier {tier!r}; valid tiers: {', '.join(TIERS)} (newest, {LATEST_VERSION}) "
                     f"or a versioned id: {', '.join(TIER_IDS)}")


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
    """Look up a tier by name (newest version) or id (``high-v1``), or take a spec, and
    apply overrides, validated."""
    spec = tier if isinstance(tier, TierSpec) else resolve_tier(tier)
    if overrides:
        spec = apply_overrides(spec, overrides)
    return spec.validate()


def expand_tiers(arg: str) -> list[str]:
    """A command line's ``--tier``: ``all`` (the newest version of every tier),
    ``all-v1`` (every tier at one version), a tier name (its newest version) or a
    versioned id such as ``high-v1``. Returns the tier names or ids to run."""
    if arg == "all":
        return tier_names()
    if isinstance(arg, str) and arg.startswith("all-"):
        version = arg[len("all-"):]
        if all(version in versions for versions in TIER_VERSIONS.values()):
            return tier_names(version)
    if arg in TIERS or arg in TIER_IDS:
        return [arg]
    versions = sorted({v for versions in TIER_VERSIONS.values() for v in versions})
    raise MjnavError(f"unknown tier {arg!r}; valid: {', '.join(TIERS)} (newest, {LATEST_VERSION}), "
                     f"a versioned id ({', '.join(TIER_IDS)}), all, or {', '.join('all-' + v for v in versions)}")


TIER_HELP = (f"{', '.join(TIERS)} (the newest version, {LATEST_VERSION}), a versioned id such as high-v1, "
             f"all, or all-v1")
"""``--tier`` help text shared by the commands."""
