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


def schedule(cycles: int = 3, frames_per_cycle: int = 24, step: float = 0.5):
    """The walk's plan: `at(frame)` gives the hips (y, z) and each foot's ankle (y, z) in world space, and the
    frames each foot is planted, {"L": [(first, last), ...], "R": [...]} (clipped to the walk)."""
    speed = 2 * step / frames_per_cycle  # metres per frame
    stance = 0.6 * frames_per_cycle
    end = cycles * frames_per_cycle + 1
    spans = {side: [(1 + (k + phase) * frames_per_cycle, 1 + (k + phase) * frames_per_cycle + stance)
                    for k in range(-1, cycles + 1)] for side, phase in (("L", 0.0), ("R", 0.5))}

    def at(frame: float):
        hips = np.array([-speed * (frame - 1),
                         HIPS_REST[1] - 0.11 + 0.012 * math.cos(4 * math.pi * (frame - 1) / frames_per_cycle)])
        ankles = {}
        for side, own in spans.items():
            for i, (a, b) in enumerate(own):
                y_at = -speed * ((a + b) / 2 - 1)  # the foot stands where the hips pass its stance's middle
                if a <= frame <= b:
                    ankles[side] = np.array([y_at, ANKLE_HEIGHT])
                elif i + 1 < len(own) and b < frame < own[i + 1][0]:
                    y_next = -speed * ((own[i + 1][0] + own[i + 1][1]) / 2 - 1)
                    s = (frame - b) / (own[i + 1][0] - b)
                    e = s * s * (3 - 2 * s)
                    ankles[side] = np.array([y_at + (y_next - y_at) * e,
                                             ANKLE_HEIGHT + 0.10 * math.sin(math.pi * s)])
        return hips, ankles

    planted = {side: [(max(a, 1.0), min(b, float(end))) for a, b in own if b >= 1 and a <= end]
               for side, own in spans.items()}
    return at, planted, end


def walk_poses(cycles: int = 3, frames_per_cycle: int = 24, step: float = 0.5, key_every: int = 2):
    """[(frame, rotations)], [(frame, hips location)] and the frames each foot is planted: {bone: [(a, b), ...]}."""
    at, planted, end = schedule(cycles, frames_per_cycle, step)
    keys, locs = [], []
    for frame in range(1, end + 1, key_every):
        hips, ankles = at(frame)
        pose = ch.neutral_pose()
        for side, sign in (("L", 1.0), ("R", -1.0)):
            thigh, shin = _leg(hips + HIP_OFFSET, ankles[side])
            pose[f"thigh.{side}"] = _axis_x(thigh)
            pose[f"shin.{side}"] = _axis_x(shin)
            pose[f"foot.{side}"] = _axis_x(-(thigh + shin))  # flat on the floor
            swing = 18.0 * math.sin(2 * math.pi * (frame - 1) / frames_per_cycle) * sign
            pose[f"upper_arm.{side}"] = ch.arm_rotation(78, swing, f".{side}")
        keys.append((frame, pose))
        # The hips bone's local axes: X world +X, Y world up, Z world forward (-Y).
        locs.append((frame, {"hips": (0.0, hips[1] - HIPS_REST[1], -hips[0])}))
    return keys, locs, {f"foot.{side}": spans for side, spans in planted.items()}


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


def feet_paths(obj, actions, frames, path: str, titles, planted=None) -> str:
    """Both feet's paths seen from above, one column per action (top row: the ankles' world x/y over the walk;
    dots: the frames in `planted`, {bone: [(first, last), ...]}), and below it how far each foot drifts along the
    floor during each of those spans, in cm from where it was at the span's first frame (flat at 0: planted)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from . import pictures

    frames = np.asarray(frames, dtype=np.float64)
    fig, axes = plt.subplots(2, len(actions), figsize=(4.6 * len(actions), 9.0), sharey="row",
                             gridspec_kw={"height_ratios": [3, 1.3]})
    for col, (act, title) in enumerate(zip(actions, titles)):
        with pictures._assigned(obj, act):
            pos = pictures.pose_positions(obj, frames)
        top, low = axes[0, col], axes[1, col]
        for bone, color in (("foot.L", "#2f6db5"), ("foot.R", "#e07b24")):
            p = pos[bone][:, 0]
            top.plot(p[:, 0], p[:, 1], color=color, lw=1.2, label=bone)
            for a, b in (planted or {}).get(bone, []):
                down = (frames >= a) & (frames <= b)
                top.scatter(p[down, 0], p[down, 1], s=14, color=color, zorder=3)
                drift = np.linalg.norm(p[down, :2] - p[down][0, :2], axis=1) * 100.0
                low.plot(frames[down], drift, color=color, lw=2)
        top.set_title(title, fontsize=11)
        top.set_xlim(-0.5, 0.5)
        top.set_aspect("equal")
        top.grid(alpha=0.3)
        top.set_xlabel("x (m)")
        low.grid(alpha=0.3)
        low.set_xlabel("frame")
    axes[0, 0].set_ylabel("y (m): the walk goes towards -y")
    axes[1, 0].set_ylabel("drift in a contact (cm)")
    axes[0, 0].legend(loc="upper right")
    fig.suptitle("Feet seen from above (dots: frames where the walk was built with the foot planted)")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path
