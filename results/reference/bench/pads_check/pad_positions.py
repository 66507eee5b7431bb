"""Where each hand's pads really are at a few pad gaps, in the jaw frame (x along the arrow to the d1
pad, y to its left, origin at the TCP, millimetres): the pad faces' centres, the line from the pair's
centre to the single pad (degrees from the jaw axis) and each pad's normal.

    python results/reference/bench/pads_check/pad_positions.py > pad_positions.txt
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from harness.sim.world import build_world

for name in ("three-finger", "parallel"):
    scene = build_world([], name).scene
    gripper, data = scene.gripper, scene.data
    yaw = gripper.jaw_axis_yaw
    to_jaw = np.array([[math.cos(yaw), math.sin(yaw), 0], [-math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
    print(name, "jaw_axis_yaw deg", round(math.degrees(yaw), 2))
    for opening in (0.03, 0.045, 0.06, 0.08, 0.1):
        gripper.set_wrist_pose(data, [0, 0, 0.3, 0.0, 0, 0])
        gripper.set_shape(data, opening)
        mujoco.mj_forward(scene.model, data)
        tcp, faces = gripper.tcp(data), gripper._pad_faces(scene.model, data)
        centre = {finger: (faces[finger] - tcp) @ to_jaw.T for finger in (1, 2, 3)}
        pair = np.mean([centre[f] for f in (2, 3) if f not in gripper.frozen_fingers], axis=0)
        line = math.degrees(math.atan2(centre[1][1] - pair[1], centre[1][0] - pair[0]))
        print(f" opening {opening} gap {gripper._gap(scene.model, data):.4f} axis-line deg {line:.2f}")
        for finger, geom in zip((1, 2, 3), gripper._pads, strict=True):
            normal = data.geom_xmat[geom].reshape(3, 3)[:, 2] @ to_jaw.T
            x, y, z = centre[finger] * 1000
            nx, ny, nz = normal
            print(f"    pad{finger} face({x:.1f},{y:.1f},{z:.1f}) normal({nx:.2f},{ny:.2f},{nz:.2f})")
