"""The v2 tiers' terrain features and ground surfaces, as a frozen spec (part of ``TierSpec``)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class TerrainFeatures:
    """Heightfield features and ground surfaces composed per world (the v2 tiers).

    Every count is 0 in the v1 tiers, whose terrain is the rolling hills alone.
    Features are drawn from their own random stream, so the obstacles, movers,
    passages and goal distances of a world follow the same draws with or without
    them. Sizes are mjnav choices, graded against the robot's analytic limits
    (``mjnav.sim.limits``): each kind has some instances a wheeled robot can
    drive and some it cannot.
    """

    mesas: int = 0
    """Plateaus with one ramp side (drivable or not) and steep cliff sides."""
    mesa_height: tuple[float, float] = (0.2, 0.4)
    """Plateau height range, m."""
    mesa_size: tuple[float, float] = (1.5, 3.0)
    """Plateau half-extent range, m."""
    ramp_grade_deg: tuple[float, float] = (10.0, 50.0)
    """Ramp grade range, degrees; the robot climbs about 37 on ordinary ground."""
    ridges: int = 0
    """Long embankments whose flanks are side slopes, gentle or steep."""
    ridge_height: tuple[float, float] = (0.15, 0.45)
    """Embankment height range, m."""
    ridge_slope_deg: tuple[float, float] = (15.0, 60.0)
    """Flank slope range, degrees."""
    steps: int = 0
    """Straight ledges: the ground on one side is higher by a step."""
    step_height: tuple[float, float] = (0.03, 0.2)
    """Ledge height range, m (heightfield cells make a step a one-cell ramp)."""
    ditches: int = 0
    """Straight trenches across the ground."""
    ditch_depth: tuple[float, float] = (0.1, 0.35)
    """Trench depth range, m."""
    ditch_width: tuple[float, float] = (0.4, 1.2)
    """Trench width range, m."""
    craters: int = 0
    """Round bowls with a raised rim."""
    crater_radius: tuple[float, float] = (0.8, 2.0)
    """Crater radius range, m."""
    crater_depth: tuple[float, float] = (0.15, 0.4)
    """Crater depth range, m."""
    rough_patches: int = 0
    """Patches of random bumps on the heightfield grid."""
    rough_amplitude: tuple[float, float] = (0.02, 0.08)
    """Rough patches' peak-to-trough height range, m."""
    boulder_fields: int = 0
    """Fields of heightfield boulders comparable to the wheel radius."""
    boulders_per_field: int = 10
    """Boulders in each field."""
    boulder_radius: tuple[float, float] = (0.1, 0.3)
    """Boulder footprint radius range, m (the wheel radius is 0.08 m)."""
    boulder_height: tuple[float, float] = (0.03, 0.25)
    """Boulder height range, m: the low ones are driven over, the high ones not."""
    patch_radius: tuple[float, float] = (1.0, 2.5)
    """Radius range of rough, boulder, mud and ice patches, m."""
    mud_patches: int = 0
    """Low-friction mud patches."""
    ice_patches: int = 0
    """Very low friction ice patches."""
    ground_friction: float = 1.2
    """Wheel/ground friction on ordinary ground (the v1 wheel's 1.2, which wins MuJoCo's
    max rule against the v1 terrain's 1.0)."""
    mud_friction: float = 0.5
    """Wheel/ground friction on mud."""
    ice_friction: float = 0.15
    """Wheel/ground friction on ice."""

    @property
    def any(self) -> bool:
        """Whether this composes anything beyond the rolling hills."""
        return any(getattr(self, f) for f in FEATURE_COUNTS)


FEATURE_COUNTS = ("mesas", "ridges", "steps", "ditches", "craters", "rough_patches", "boulder_fields",
                  "mud_patches", "ice_patches")
"""The count fields: a spec composes features when any of them is non-zero."""
