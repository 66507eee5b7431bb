"""What a camera sees against what collides: an object's hulls measured against its visual mesh."""

from __future__ import annotations

import mujoco
import numpy as np

from harness.sim.collision_fidelity import compare_hits, hull_departure


def test_a_hull_counts_where_it_stands_in_front_of_the_visual_surface_or_well_out_of_its_outline():
    visual = np.full((10, 10), np.nan)
    visual[2:8, 2:8] = 1.0
    hull = visual.copy()
    hull[2:8, 2] = 0.99  # 1 cm in front of the surface: counts
    hull[2:8, 3] = 0.997  # 3 mm: within the 5 mm tolerance
    hull[2:8, 4] = 0.97  # 3 cm: counts, and deep
    hull[2:8, 8] = 1.0  # one 4 mm pixel out of the outline: a hull a hair wider than the mesh
    hull[2:8, 9] = 1.0  # two pixels, 8 mm: counts, whatever its depth
    hull[7, 5:8] = np.nan  # the camera sees it, nothing collides with it
    found = compare_hits(visual, hull, spacing_m=0.004, tolerance_m=0.005)
    assert (found.rays, found.hull_in_front, found.deep_in_front, found.visual_only) == (48, 18, 6, 3)
    assert found.share(found.hull_in_front) == 18 / 48


def _boxes(hull_height: float) -> mujoco.MjModel:
    """A 4 cm cube drawn in the visual group and collided as a box ``hull_height`` tall on the same base."""
    half = hull_height / 2
    return mujoco.MjModel.from_xml_string(f"""
    <mujoco><worldbody><body>
      <geom type="box" size="0.02 0.02 0.02" group="1" contype="0" conaffinity="0"/>
      <geom type="box" size="0.02 0.02 {half}" pos="0 0 {half - 0.02}" group="3" rgba="0 0 0 0"/>
    </body></worldbody></mujoco>""")


def test_hulls_that_match_the_visual_mesh_do_not_depart_and_a_taller_one_does_from_above_and_the_sides():
    def corners(height: float) -> np.ndarray:
        return np.array([[x, y, z] for x in (-0.02, 0.02) for y in (-0.02, 0.02) for z in (-0.02, height - 0.02)])

    same = hull_departure(_boxes(0.04), corners(0.04))
    assert same.rays > 0 and same.hull_in_front == same.visual_only == 0
    looking_down = 41 * 41  # the top face's rays, 1 mm apart
    taller = hull_departure(_boxes(0.05), corners(0.05))  # 1 cm: in front from above, out of the outline sideways
    assert looking_down <= taller.hull_in_front < looking_down + 4 * 41 * 6
    assert taller.deep_in_front == 0 and taller.visual_only == 0
    much_taller = hull_departure(_boxes(0.08), corners(0.08))  # 4 cm: deep from above
    assert looking_down <= much_taller.deep_in_front < much_taller.hull_in_front
