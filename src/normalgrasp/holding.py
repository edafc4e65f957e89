"""Stage 8b, what holds the object once it is lifted (beyond the thesis; issue 12, item 6).

The score of eqs. 3.2-3.5 measures how well the pads' normals match the surface, not whether
the grasp will hold the object against gravity. For each grasp of the ranking pool (the
robustness stage's spread candidates) this stage finds

* ``contact_areas`` (k, 2), m^2: the area of each pad's face covered by its contact points
  (their projections on the pad plane, counted on a 2 mm grid, so to about a cell around the
  edge). A pad resting on a rim or an edge covers a few square millimetres and resists little
  twisting;
* ``gravity_levers`` (k,), m: the lever arm of gravity about the grasp axis, the component
  across that axis of the offset from the axis to the object's centre of mass (the centroid of
  its seen and guessed points). A grasp at the end of a long handle turns the object out of
  the pads: gravity's torque about the axis is ``m g lever``, while the pads resist at most
  about ``2 mu F r`` for a patch of radius ``r``.

* ``holding`` (k,): the chance that the pads' friction holds the object against gravity's
  torque about the grasp axis, from the torque balance of two soft contacts. Each pad pressing
  with ``F`` on a patch of area ``A`` resists a twist of up to ``(2/3) mu F r`` (uniform pressure
  on a disc of radius ``r = sqrt(A / pi)``); gravity turns the object with ``m g lever``. The
  grasp holds while ``m g lever <= (2/3) mu F (r_left + r_right)``. The mass is unknown: it is
  the volume of the object's convex hull (seen and guessed points) times a density drawn
  log-uniformly from ``[density_low, density_high]`` (foam and packaging to solid plastic and
  food); ``holding`` is the fraction of that range under which the grasp holds. It is 1 for a
  grasp through the centre of mass, or on large patches, and falls for a grasp near the end of a
  long object or on a rim or an edge, where a real arm's lift turns the object out of the pads.
  With ``rank`` (default) the ranking multiplies the robust score by it. Without a table plane
  the direction of gravity is unknown and ``holding`` is NaN (not ranked on).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PATCH_CELL = 0.002  # m, grid on the pad face for the contact area
GRAVITY = 9.81  # m/s^2
HULL_POINTS = 4000  # the object hull is taken over at most about this many of its points


@dataclass(frozen=True)
class HoldingParams:
    """grip_force : N, the force each pad presses with (70 N: a Franka hand's continuous force).
    density_low, density_high : kg/m^3, the range of the object's mean density over its convex
    hull (100: a packaging box of foam or cereal; 1500: solid plastic, food, full cans).
    rank : multiply the robust score by ``holding`` when ranking (False: report it only).
    The pads' friction coefficient is ``robustness.friction``."""

    grip_force: float = 70.0
    density_low: float = 100.0
    density_high: float = 1500.0
    rank: bool = True

    def __post_init__(self):
        from .errors import ConfigError

        if not self.grip_force > 0:
            raise ConfigError(f"holding.grip_force must be > 0 N, got {self.grip_force}")
        if not 0 < self.density_low <= self.density_high:
            raise ConfigError("holding.density_low and density_high (kg/m^3) must satisfy 0 < low <= high, "
                              f"got {self.density_low} and {self.density_high}")


def hull_volume(points_world: np.ndarray, at_most: int = HULL_POINTS) -> float:
    """Volume (m^3) of the convex hull of ``points_world (n, 3)`` (every ``n // at_most``-th point
    of a larger cloud: a dense surface's hull barely changes); 0 when it is flat or too small."""
    from scipy.spatial import ConvexHull, QhullError

    points_world = points_world[::max(1, len(points_world) // at_most)]
    if len(points_world) < 4:
        return 0.0
    try:
        return float(ConvexHull(points_world).volume)
    except (QhullError, ValueError):
        return 0.0


def holding(contact_areas: np.ndarray, levers: np.ndarray, volumes: np.ndarray, friction: float,
            params: HoldingParams) -> np.ndarray:
    """``(k,)`` fraction of the density range under which friction holds the object against
    gravity's torque (module docstring): ``contact_areas (k, 2)`` m^2, ``levers (k,)`` m,
    ``volumes (k,)`` m^3 the object's hull. NaN areas (unknown) give NaN."""
    radii = np.sqrt(np.asarray(contact_areas, dtype=float) / np.pi).sum(axis=1)
    capacity = (2.0 / 3.0) * friction * params.grip_force * radii  # N m, both pads
    load_per_density = np.asarray(volumes, dtype=float) * GRAVITY * np.asarray(levers, dtype=float)  # N m per kg/m^3
    with np.errstate(divide="ignore", invalid="ignore"):
        limit = capacity / load_per_density  # the largest density that holds
        span = np.log(params.density_high / params.density_low)
        if span == 0:
            out = (limit >= params.density_low).astype(float)
        else:
            out = np.clip(np.log(limit / params.density_low) / span, 0.0, 1.0)
    out = np.where(load_per_density <= 0, 1.0, out)
    return np.where(np.isnan(radii), np.nan, out)


def contact_area(points_pad: np.ndarray) -> float:
    """Area (m^2) covered by ``points_pad (n, 2)``, points projected on the pad face (m)."""
    if len(points_pad) == 0:
        return 0.0
    cells = np.floor(points_pad / PATCH_CELL).astype(np.int64)
    cells -= cells.min(axis=0)
    keys = cells[:, 0] * (int(cells[:, 1].max()) + 1) + cells[:, 1]  # one integer per cell
    return float(len(np.unique(keys)) * PATCH_CELL ** 2)


def gravity_lever(grasp2world: np.ndarray, contacts_world: np.ndarray, centre_of_mass_world: np.ndarray,
                  up_world: np.ndarray) -> float:
    """The lever arm (m) of gravity (along ``-up_world``) about the axis through the two contacts."""
    axis = contacts_world[1] - contacts_world[0]
    norm = np.linalg.norm(axis)
    axis = axis / norm if norm > 0 else grasp2world[:3, 0]
    offset = centre_of_mass_world - contacts_world.mean(axis=0)
    return float(abs(np.cross(offset, up_world) @ axis))
