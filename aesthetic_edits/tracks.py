# SPDX-License-Identifier: GPL-3.0-or-later
"""Tracks: one time-ordered track per degree of freedom (paper, section 4.1).

A DOF is a whole joint channel: a bone's quaternion is *one* rotational DOF with four components, an Euler rotation
one DOF with three, a location one DOF with three. The track keeps the keys of all its components on shared times;
key data stays in arrays (never one Python object per key) so dense motion-capture maps without blowing up.

Key arrays follow Blender's F-curve model, so the Blender mapping is a copy, not a translation: `handle_left` and
`handle_right` are absolute (frame, value) points, `interpolation`, `easing` and the handle types are Blender's int
enums. A key's interpolation shapes the segment to its right.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from . import curves

ROTATION_CHANNELS = ("rotation_quaternion", "rotation_euler", "rotation_axis_angle")
TRANSFORM_CHANNELS = ROTATION_CHANNELS + ("location", "scale")
EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")

# Blender's int enums, as foreach_get returns them.
CONSTANT, LINEAR, BEZIER = 0, 1, 2
HANDLE_FREE, HANDLE_AUTO, HANDLE_VECTOR, HANDLE_ALIGNED, HANDLE_AUTO_CLAMPED = 0, 1, 2, 3, 4


@dataclass(frozen=True)
class Dof:
    """What a track animates: `pose.bones["upper_arm.L"].rotation_quaternion`, or any other animated property."""

    index: int  # the DOF number used in labels (wave_0_1_23 is DOF 23)
    data_path: str
    components: tuple[int, ...]  # the F-curve array indices this track holds, in order
    bone: str | None = None
    channel: str | None = None  # rotation_quaternion, rotation_euler, ..., or None for other properties
    rotation_mode: str | None = None  # QUATERNION, AXIS_ANGLE or an Euler order for rotation DOFs

    @property
    def is_rotation(self) -> bool:
        return self.channel in ROTATION_CHANNELS

    @property
    def is_whole_rotation(self) -> bool:
        """True when every component of the rotation is animated, so it can be edited as one joint."""
        size = 3 if self.channel == "rotation_euler" else 4
        return self.is_rotation and self.components == tuple(range(size))

    @property
    def name(self) -> str:
        if self.bone is not None and self.channel is not None:
            return f"{self.bone}.{self.channel}"
        return self.data_path


def frozen(a: np.ndarray) -> bool:
    """Is the array read-only all the way down: it and every array it views (so no numpy write can reach its
    bytes)? A track shares such an array as it is (`Track._snapshot`)."""
    while isinstance(a, np.ndarray):
        if a.flags.writeable:
            return False
        a = a.base
    return a is None or isinstance(a, bytes)


def freeze(*arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    """Make arrays that nobody else holds (nor any array they are views of) read-only, with the arrays they view,
    so a `Track` made of them shares them instead of copying. Returns them."""
    for a in arrays:
        while isinstance(a, np.ndarray):
            a.flags.writeable = False
            a = a.base
    return arrays


@dataclass
class Track:
    """The keys of one DOF, with the tension of each transition element and the key-pose structure."""

    dof: Dof
    times: np.ndarray  # (n,) float64 frames, strictly increasing
    values: np.ndarray  # (n, c) float64
    handle_left: np.ndarray  # (n, c, 2) float64 absolute (frame, value)
    handle_right: np.ndarray  # (n, c, 2)
    interpolation: np.ndarray  # (n, c) int32
    easing: np.ndarray  # (n, c) int32
    handle_left_type: np.ndarray  # (n, c) int32
    handle_right_type: np.ndarray  # (n, c) int32
    tension: np.ndarray = field(default=None)  # (n,) tension of the element ending at each key; NaN inherits
    pose_keys: np.ndarray = field(default=None)  # (m,) indices of keys that are key poses (first key included)
    resampled: bool = False  # components had different key times and were brought onto shared ones
    segment_pose: np.ndarray = field(default=None)  # (m-1,) pose number each pose-to-pose segment ends at; -1 hold
    source: np.ndarray = field(default=None)  # (n,) the F-curve key each key came from, -1 for a new key
    unread: frozenset = frozenset()  # key arrays the mapping did not read (placeholders, never written back)
    dense: bool = False  # a key on every frame (mocap, bakes): holds are found within the key-pose tolerance
    seam: bool = False  # the action loops and this DOF's first and last keys are one pose (see hierarchy.Loop)
    _original: tuple = field(default=None, repr=False)

    def __post_init__(self) -> None:
        n = len(self.times)
        if self.tension is None:
            self.tension = np.full(n, np.nan)
        if self.pose_keys is None:
            self.pose_keys = np.arange(n)
        if self.source is None:
            self.source = np.arange(n)
        self._original = self._snapshot()

    # -- basic shape -----------------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.times)

    @property
    def size(self) -> int:
        return self.values.shape[1]

    def _snapshot(self) -> tuple:
        """The keys as read, read-only: never changed, so they can be shared by copies and known by identity.

        Copy on write: the track's own key arrays *are* these until an edit changes one (`writable`), so reading a
        track keeps no second copy of its keys. An array given to the track is copied, unless it is read-only all
        the way down (it and every array it is a view of), as the mapping's reads and `original()` give them: only
        then can nothing write to it, so it is shared as it is."""
        out = []
        for name in self._FIELDS:
            a = getattr(self, name)
            if not frozen(a):
                a = a.copy()
                a.flags.writeable = False
            setattr(self, name, a)
            out.append(a)
        return tuple(out)

    _FIELDS = ("times", "values", "handle_left", "handle_right", "interpolation", "easing", "handle_left_type",
               "handle_right_type")

    def writable(self, *names: str) -> "Track":
        """Give the track its own copies of the key arrays `names` (`_FIELDS` names; none given: all of them) that
        are still the read-only keys as read, so they can be changed in place. Every in-place write of a key array
        goes through here first; a write without it fails (the arrays are read-only), never changing the original
        silently. Returns the track."""
        for name in names or self._FIELDS:
            a = getattr(self, name)
            if not a.flags.writeable:
                setattr(self, name, a.copy())
        return self

    def changed_fields(self) -> set[str]:
        """Which key arrays differ from what was read (empty: nothing to write back)."""
        out = set()
        for name, b in zip(self._FIELDS, self._original):
            a = getattr(self, name)
            if a is not b and (a.shape != b.shape or not (a == b).all()):
                out.add(name)
        return out

    def as_keyed(self, name: str) -> np.ndarray:
        """The key array `name` (a `_FIELDS` name) for a memo key: the read-only array as read when the track still
        holds exactly that (its digest is known by identity), else the track's own."""
        a, b = getattr(self, name), self._original[self._FIELDS.index(name)]
        return b if a is b or (a.shape == b.shape and (a == b).all()) else a

    def keys_changed(self) -> bool:
        """True when the keys differ from what was read, so the curves must be written back."""
        for name, b in zip(self._FIELDS, self._original):
            a = getattr(self, name)
            if a is not b and (a.shape != b.shape or not (a == b).all()):
                return True
        return False

    def original(self) -> "Track":
        """A fresh track of the keys as they were read (before any edit): it shares the read-only arrays, which
        it copies when it is edited (`writable`)."""
        return Track(self.dof, *self._original, resampled=self.resampled, dense=self.dense, unread=self.unread)

    def unedited(self) -> "Track":
        """The track as it was read, sharing the read-only arrays it keeps (no copy: for reading only; writing to it
        fails). `original()` gives a copy to edit."""
        out = copy.copy(self)
        (out.times, out.values, out.handle_left, out.handle_right, out.interpolation, out.easing,
         out.handle_left_type, out.handle_right_type) = self._original
        out.tension = np.full(len(out.times), np.nan)
        out.pose_keys, out.source, out.segment_pose, out.seam = np.arange(len(out.times)), \
            np.arange(len(out.times)), None, False
        return out

    def value_at(self, t: float | np.ndarray) -> np.ndarray:
        """The DOF's value at t (Blender's interpolation, per component; rotations are not renormalised)."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        at_keys = self._keys_at(t)
        if at_keys is not None:  # every time on a key (dense motion sampled on its frames): the keys' own values
            return self.values[at_keys].astype(np.float32).astype(np.float64)
        # every component in one batch (the same bits as curves.evaluate one by one)
        return curves.evaluate_many([(np.stack([self.times, self.values[:, c]], axis=1), self.handle_left[:, c],
                                      self.handle_right[:, c], self.interpolation[:, c], self.easing[:, c])
                                     for c in range(self.size)], t)

    def _keys_at(self, t: np.ndarray) -> np.ndarray | None:
        """The key each time falls on, as Blender's evaluation snaps a time to a key (`curves.evaluate`: within
        its snap distance, in float32), or None if any time falls between keys."""
        if len(self.times) < 2 or len(t) == 0:
            return None
        x, f = self.times.astype(np.float32), t.astype(np.float32)
        seg = np.clip(np.searchsorted(x, f, side="right") - 1, 0, len(x) - 2)
        left = np.abs(f - x[seg]) <= curves.KEY_SNAP
        right = ~left & (np.abs(x[seg + 1] - f) <= curves.KEY_SNAP)
        if not np.all(left | right):
            return None
        return seg + right

    # -- structure -------------------------------------------------------------------------------------------
    def segment_is_flat(self, tolerance: float = 0.0) -> np.ndarray:
        """(m-1,) for each pose-to-pose segment: does the DOF stay (within tolerance) where it was? A hold."""
        p = self.pose_keys
        if len(p) < 2:
            return np.zeros(0, dtype=bool)
        # Max deviation of any key in the segment from the segment's first key.
        start_vals = self.values[p[:-1]]
        seg_id = np.searchsorted(p, np.arange(len(self.times)), side="right") - 1
        seg_id = np.clip(seg_id, 0, len(p) - 2)
        dev = np.abs(self.values - start_vals[seg_id]).max(axis=1)
        worst = np.zeros(len(p) - 1)
        np.maximum.at(worst, seg_id, dev)
        # The segment's end key belongs to it too.
        worst = np.maximum(worst, np.abs(self.values[p[1:]] - start_vals).max(axis=1))
        return worst <= tolerance

    def insert_keys(self, after: np.ndarray, times: np.ndarray) -> np.ndarray:
        """Insert a copy of key `after[i]` at `times[i]`, right after it (the hold keys a succession makes).

        The copy keeps the key's value, shape and handles (shifted with it). Returns the new keys' indices.
        """
        after = np.asarray(after, dtype=np.int64)
        times = np.asarray(times, dtype=np.float64)
        if len(after) == 0:
            return after
        if len(np.unique(after)) != len(after):
            raise ValueError("at most one inserted key per original key")
        src = np.sort(np.concatenate([np.arange(len(self.times)), after]), kind="stable")
        positions = np.searchsorted(src, after, side="right") - 1  # the second occurrence is the copy
        for name in ("times", "values", "handle_left", "handle_right", "interpolation", "easing",
                     "handle_left_type", "handle_right_type", "tension", "source"):
            setattr(self, name, getattr(self, name)[src].copy())
        shift = times - self.times[positions]
        self.times[positions] = times
        self.handle_left[positions, :, 0] += shift[:, None]
        self.handle_right[positions, :, 0] += shift[:, None]
        self.tension[positions] = np.nan
        is_new = np.zeros(len(src), dtype=bool)
        is_new[positions] = True
        if self.segment_pose is not None:
            # Each copy splits off a hold before the element it now starts.
            at = np.searchsorted(self.pose_keys, after)
            self.segment_pose = np.insert(self.segment_pose, at, -1)
        # The copy starts the delayed element, so it bounds a segment: the hold before it.
        self.pose_keys = np.union1d(np.flatnonzero(~is_new)[self.pose_keys], positions)
        self._check()
        return positions

    def _check(self) -> None:
        if len(self.times) > 1 and not np.all(np.diff(self.times) > 0):
            raise AssertionError(f"{self.dof.name}: key times must stay strictly increasing")
