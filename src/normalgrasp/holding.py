"""Stage 8b, what holds the object once it is lifted (beyond the thesis; issue 12, item 6).

The score of eqs. 3.2-3.5 measures how well the pads' normals match the surface, not whether
the grasp will hold the object against gravity. For each returned grasp this stage reports

* ``contact_areas`` (k, 2), m^2: the area of each pad's face covered by its contact points
  (their projections on the pad plane, counted on a 2 mm grid, so to about a cell around the
  edge). A pad resting on a rim or an edge covers a few square millimetres and resists little
  twisting;
* ``gravity_levers`` (k,), m: the lever arm of gravity about the grasp axis, the component
  across that axis of the offset from the axis to the object's centre of mass (the centroid of
  its seen and guessed points). A grasp at the end of a long handle turns the object out of
  the pads: gravity's torque about the axis is ``m g lever``, while the pads resist at most
  about ``2 mu F r`` for a patch of radius ``r``.

These are reported, not yet folded into the ranking: the simulated benchmark's objects weigh
at most 0.6 kg against 2 x 70 N of grip, where neither decides a trial.
"""

from __future__ import annotations

import numpy as np

PATCH_CELL = 0.002  # m, grid on the pad face for the contact area


def contact_area(points_pad: np.ndarray) -> float:
    """Area (m^2) covered by ``points_pad (n, 2)``, points projected on the pad face (m)."""
    if len(points_pad) == 0:
        return 0.0
    cells = np.unique(np.floor(points_pad / PATCH_CELL).astype(np.int64), axis=0)
    return float(len(cells) * PATCH_CELL ** 2)


def gravity_lever(grasp2world: np.ndarray, contacts_world: np.ndarray, centre_of_mass_world: np.ndarray,
                  up_world: np.ndarray) -> float:
    """The lever arm (m) of gravity (along ``-up_world``) about the axis through the two contacts."""
    axis = contacts_world[1] - contacts_world[0]
    norm = np.linalg.norm(axis)
    axis = axis / norm if norm > 0 else grasp2world[:3, 0]
    offset = centre_of_mass_world - contacts_world.mean(axis=0)
    return float(abs(np.cross(offset, up_world) @ axis))
