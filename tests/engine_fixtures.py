# SPDX-License-Identifier: GPL-3.0-or-later
"""Small characters and tracks built in numpy for the engine tests (no Blender)."""

from __future__ import annotations

import numpy as np

from aesthetic_edits import rotations as rot
from aesthetic_edits.representation import UnderlyingRepresentation, build_action
from aesthetic_edits.skeleton import Skeleton
from aesthetic_edits.tracks import BEZIER, HANDLE_AUTO_CLAMPED, Dof, Track

# name, parent, head, tail (metres, Z up, arms out along +-X)
HUMANOID = [
    ("hips", None, (0, 0, 1.0), (0, 0, 1.1)),
    ("spine", "hips", (0, 0, 1.1), (0, 0, 1.3)),
    ("chest", "spine", (0, 0, 1.3), (0, 0, 1.5)),
    ("neck", "chest", (0, 0, 1.5), (0, 0, 1.6)),
    ("head", "neck", (0, 0, 1.6), (0, 0, 1.8)),
    ("shoulder.L", "chest", (0.05, 0, 1.45), (0.18, 0, 1.45)),
    ("upper_arm.L", "shoulder.L", (0.18, 0, 1.45), (0.46, 0, 1.45)),
    ("forearm.L", "upper_arm.L", (0.46, 0, 1.45), (0.72, 0, 1.45)),
    ("hand.L", "forearm.L", (0.72, 0, 1.45), (0.8, 0, 1.45)),
    ("shoulder.R", "chest", (-0.05, 0, 1.45), (-0.18, 0, 1.45)),
    ("upper_arm.R", "shoulder.R", (-0.18, 0, 1.45), (-0.46, 0, 1.45)),
    ("forearm.R", "upper_arm.R", (-0.46, 0, 1.45), (-0.72, 0, 1.45)),
    ("hand.R", "forearm.R", (-0.72, 0, 1.45), (-0.8, 0, 1.45)),
    ("thigh.L", "hips", (0.1, 0, 1.0), (0.1, 0, 0.55)),
    ("shin.L", "thigh.L", (0.1, 0, 0.55), (0.1, 0, 0.1)),
    ("thigh.R", "hips", (-0.1, 0, 1.0), (-0.1, 0, 0.55)),
    ("shin.R", "thigh.R", (-0.1, 0, 0.55), (-0.1, 0, 0.1)),
]


def bone_matrix(head, tail, roll_axis=(0.0, -1.0, 0.0)) -> np.ndarray:
    """A rest matrix with +Y along the bone (like Blender's Bone.matrix_local)."""
    head, tail = np.asarray(head, float), np.asarray(tail, float)
    y = (tail - head) / np.linalg.norm(tail - head)
    ref = np.asarray(roll_axis, float)
    if abs(np.dot(ref, y)) > 0.99:
        ref = np.array([0.0, 0.0, 1.0])
    x = np.cross(y, ref)
    x /= np.linalg.norm(x)
    z = np.cross(x, y)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, z, head
    return m


def humanoid() -> Skeleton:
    names = [b[0] for b in HUMANOID]
    parents = [names.index(b[1]) if b[1] else -1 for b in HUMANOID]
    rest = np.stack([bone_matrix(b[2], b[3]) for b in HUMANOID])
    lengths = [np.linalg.norm(np.subtract(b[3], b[2])) for b in HUMANOID]
    return Skeleton(names, np.array(parents), rest, np.array(lengths))


def make_track(index: int, bone: str, channel: str, times, values, mode: str | None = None) -> Track:
    times = np.asarray(times, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64).reshape(len(times), -1)
    n, c = values.shape
    third = np.gradient(times)[:, None] / 3.0 if n > 1 else np.ones((1, 1))
    hl = np.stack([np.broadcast_to(times[:, None] - third, (n, c)), values], axis=2).copy()
    hr = np.stack([np.broadcast_to(times[:, None] + third, (n, c)), values], axis=2).copy()
    if mode is None:
        mode = {"rotation_quaternion": "QUATERNION", "rotation_axis_angle": "AXIS_ANGLE"}.get(channel, "XYZ")
    dof = Dof(index, f'pose.bones["{bone}"].{channel}', tuple(range(c)), bone, channel,
              mode if channel.startswith("rotation") else None)
    return Track(dof, times, values, hl, hr, np.full((n, c), BEZIER, np.int32), np.zeros((n, c), np.int32),
                 np.full((n, c), HANDLE_AUTO_CLAMPED, np.int32), np.full((n, c), HANDLE_AUTO_CLAMPED, np.int32))


def quat_keys(angles_deg, axis=(1.0, 0.0, 0.0)) -> np.ndarray:
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return rot.quat_exp(np.radians(np.asarray(angles_deg, float))[:, None] * axis)


def posed_humanoid(frames=(1, 25, 37, 61, 80), bones=None, seed=0, fps=24.0, markers=None, **build):
    """A humanoid with quaternion keys on every listed frame for the given bones (holds where values repeat)."""
    sk = humanoid()
    rng = np.random.default_rng(seed)
    bones = bones or [n for n in sk.names if not n.startswith(("thigh", "shin"))]
    tracks = []
    for bone in bones:
        angles = rng.uniform(-40, 40, len(frames))
        angles[0] = 0.0
        if len(frames) >= 3:
            angles[2] = angles[1]  # a hold after the first pose
        axis = rng.normal(size=3)
        tracks.append(make_track(len(tracks), bone, "rotation_quaternion", frames, quat_keys(angles, axis)))
    rep = UnderlyingRepresentation(sk, tracks, fps)
    return rep, build_action("Act", rep, markers or {}, **build)
