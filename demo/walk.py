# SPDX-License-Identifier: GPL-3.0-or-later
"""A keyed walk for the demo character, with feet that really are planted (for the contacts demo and tests).

The hips travel forward (-Y) at a steady pace with a small bob; each foot is planted on the floor for 60% of the
cycle and swings to its next step for the rest. The legs are solved in their sagittal plane (the character's knees
and hips bend about world X, see `character`), the feet kept flat, and the arms swing against the legs. Keys every
`key_every` frames (Bezier), so it is keyed motion, not a bake. Blender side only.
"""

from __future__ import annotations

import math

import numpy as np

from . import character as ch

THIGH = SHIN = 0.42  # the character's leg bones
ANKLE_HEIGHT = 0.08
HIP_OFFSET = np.array([0.0, -0.03])  # hip joint below the hips bone's head, in (y, z)
HIPS_REST = np.array([0.0, 0.95])


def _axis_x(angle: float) -> tuple:
    return (math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0)


def _leg(hip: np.ndarray, ankle: np.ndarray) -> tuple[float, float]:
    """Thigh and shin angles about world X (positive: backwards / knee bent) putting the ankle at `ankle`."""
    v = ankle - hip
    d = min(float(np.linalg.norm(v)), (THIGH + SHIN) * 0.9999)
    phi = math.atan2(v[0], -v[1])  # from straight down, positive backwards (+Y)
    gamma = math.acos(np.clip((THIGH ** 2 + d ** 2 - SHIN ** 2) / (2 * THIGH * d), -1, 1))
    interior = math.acos(np.clip((THIGH ** 2 + SHIN ** 2 - d ** 2) / (2 * THIGH * SHIN), -1, 1))
    return phi - gamma, math.pi - interior


def walk_poses(cycles: int = 3, frames_per_cycle: int = 24, step: float = 0.5, key_every: int = 2):
    """[(frame, rotations)], [(frame, hips location)] and the frames each foot is planted: {bone: [(a, b), ...]}."""
    speed = 2 * step / frames_per_cycle  # metres per frame
    stance = 0.6 * frames_per_cycle
    keys, locs = [], []
    end = cycles * frames_per_cycle + 1
    planted = {"foot.L": [], "foot.R": []}
    for side, phase in (("foot.L", 0.0), ("foot.R", 0.5)):
        for k in range(-1, cycles + 1):
            a = 1 + (k + phase) * frames_per_cycle
            planted[side].append((a, a + stance))
    for frame in range(1, end + 1, key_every):
        hips_y = -speed * (frame - 1)
        bob = 0.012 * math.cos(4 * math.pi * (frame - 1) / frames_per_cycle)
        hips = np.array([hips_y, HIPS_REST[1] - 0.11 + bob])
        pose = ch.neutral_pose()
        for side, sign in (("L", 1.0), ("R", -1.0)):
            spans = planted[f"foot.{side}"]
            ankle = None
            for i, (a, b) in enumerate(spans):
                # The foot stands where the hips pass the middle of its stance.
                y_at = -speed * ((a + b) / 2 - 1)
                if a <= frame <= b:
                    ankle = np.array([y_at, ANKLE_HEIGHT])
                elif i + 1 < len(spans) and b < frame < spans[i + 1][0]:
                    y_next = -speed * ((spans[i + 1][0] + spans[i + 1][1]) / 2 - 1)
                    s = (frame - b) / (spans[i + 1][0] - b)
                    e = s * s * (3 - 2 * s)
                    ankle = np.array([y_at + (y_next - y_at) * e, ANKLE_HEIGHT + 0.10 * math.sin(math.pi * s)])
            thigh, shin = _leg(hips + HIP_OFFSET, ankle)
            pose[f"thigh.{side}"] = _axis_x(thigh)
            pose[f"shin.{side}"] = _axis_x(shin)
            pose[f"foot.{side}"] = _axis_x(-(thigh + shin))  # flat on the floor
            swing = 18.0 * math.sin(2 * math.pi * (frame - 1) / frames_per_cycle) * sign
            pose[f"upper_arm.{side}"] = ch.arm_rotation(78, swing, f".{side}")
        keys.append((frame, pose))
        # The hips bone's local axes: X world +X, Y world up, Z world forward (-Y).
        locs.append((frame, {"hips": (0.0, hips[1] - HIPS_REST[1], -hips_y)}))
    clipped = {b: [(max(a, 1.0), min(b_, float(end))) for a, b_ in s if b_ >= 1 and a <= end]
               for b, s in planted.items()}
    return keys, locs, clipped


def make_walk(obj, cycles: int = 3, key_every: int = 2):
    """Key the walk on the character; returns (action, planted frames per foot)."""
    import bpy

    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = ch.FPS, 1.0
    keys, locs, planted = walk_poses(cycles, key_every=key_every)
    act = ch.new_action(obj, "Walk")
    ch.key_pose_sequence(obj, act, keys, locations=locs)
    scene.frame_start, scene.frame_end = 1, int(keys[-1][0])
    return act, planted
