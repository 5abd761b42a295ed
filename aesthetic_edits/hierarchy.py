# SPDX-License-Identifier: GPL-3.0-or-later
"""Actions, cycles, poses and transition elements over the tracks (paper, section 4.1, Figure 1).

An action consists of cycles, a cycle of poses, a pose of the transition elements that end at it; cycles and
poses are serial, the elements of a pose run in parallel. A pose may set any subset of DOFs, and different poses can
be active on different DOFs at once. Labels follow the paper: `wave_0_1_23` is the transition element of DOF 23 in
pose 1 of cycle 0 of the action `wave`; repeated cycles append the repetition number (`wave_0_1_23_2`).

The hierarchy is a view over the tracks' key arrays: poses are a small table and each track knows, per segment
between its pose keys, which pose the segment ends at (-1 for a hold). Properties set on any level flow down and are
overridden below (`TransitionElement.get`).
"""

from __future__ import annotations

import dataclasses

import re
from dataclasses import dataclass, field

import numpy as np

from .tracks import Track

POSE_TIME_TOLERANCE = 1e-3  # frames: key columns closer than this are one pose


@dataclass(frozen=True)
class Loop:
    """The action loops from `start` to `end`: its first and last poses are one pose, between its last transition and
    its first (the DOFs whose first and last keys sit on the loop's ends and match are joined there)."""

    start: float
    end: float
    reason: str  # why it is taken as a loop, for people
    # Said so (Loop On, a Cycles modifier, Cyclic Animation) rather than only seen in equal first and last poses,
    # which a one-off gesture returning to its rest pose also has. Only a declared loop wraps a succession round.
    declared: bool = True

    @property
    def length(self) -> float:
        return self.end - self.start


@dataclass
class Pose:
    number: int  # position in the whole action
    index: int  # position within its cycle
    time: float  # frame at which its transitions end
    cycle: "Cycle"
    name: str | None = None
    properties: dict = field(default_factory=dict)
    start: float | None = None  # first frame of its key columns (poses found within a window span a few frames)

    @property
    def label(self) -> str:
        return self.cycle.action.label(self.cycle.index, self.index, repetition=self.cycle.repetition_label)


@dataclass
class Cycle:
    number: int  # position in the whole action
    index: int  # which distinct cycle this is a repetition of
    repetition: int  # 0, 1, 2 ... among the repetitions of that cycle
    action: "Action"
    poses: list[Pose] = field(default_factory=list)
    properties: dict = field(default_factory=dict)
    repeated: bool = False

    @property
    def repetition_label(self) -> int | None:
        return self.repetition if self.repeated else None

    @property
    def label(self) -> str:
        return self.action.label(self.index, repetition=self.repetition_label)


@dataclass
class TransitionElement:
    """A view of one transition on one track: keys `start_key`..`end_key`, ending at `pose`."""

    action: "Action"
    track_index: int
    start_key: int
    end_key: int
    pose: Pose
    hold: float  # frames the DOF stays put after the transition ends
    properties: dict = field(default_factory=dict)

    @property
    def track(self) -> Track:
        return self.action.tracks[self.track_index]

    @property
    def dof(self):
        return self.track.dof

    @property
    def start(self) -> float:
        return float(self.track.times[self.start_key])

    @property
    def duration(self) -> float:
        return float(self.track.times[self.end_key] - self.track.times[self.start_key])

    @property
    def initial_value(self) -> np.ndarray:
        """By definition the DOF's state when the element becomes active."""
        return self.track.values[self.start_key].copy()

    @property
    def end_value(self) -> np.ndarray:
        return self.track.values[self.end_key].copy()

    @property
    def curve(self) -> dict:
        """The shaping curve: the start key's interpolation and easing, the handles of both ends."""
        t, s, e = self.track, self.start_key, self.end_key
        return dict(interpolation=t.interpolation[s].copy(), easing=t.easing[s].copy(),
                    handle_out=t.handle_right[s].copy(), handle_in=t.handle_left[e].copy(), keys=e - s + 1)

    @property
    def tension(self) -> float | None:
        value = self.track.tension[self.end_key]
        return None if np.isnan(value) else float(value)

    @property
    def label(self) -> str:
        c = self.pose.cycle
        return self.action.label(c.index, self.pose.index, self.dof.index, c.repetition_label)

    def get(self, name: str, default=None):
        """A property as it flows down: element, then pose, cycle, action, script."""
        if name == "tension" and self.tension is not None:
            return self.tension
        for level in (self.properties, self.pose.properties, self.pose.cycle.properties, self.action.properties,
                      self.action.script_properties):
            if name in level:
                return level[name]
        return default


class Action:
    """The paper's action over a set of tracks."""

    def __init__(self, name: str, tracks: list[Track], pose_times: np.ndarray, *, pose_names: dict | None = None,
                 cycle_starts: list[float] | None = None, hold_tolerance: float = 0.0,
                 repeat_tolerance: float = 1e-4, script_properties: dict | None = None,
                 structure: dict | None = None, pose_starts: np.ndarray | None = None) -> None:
        self.name = name
        self.tracks = tracks
        self.properties: dict = {}
        self.script_properties = script_properties if script_properties is not None else {}
        self.hold_tolerance = hold_tolerance
        self.pose_times = np.asarray(pose_times, dtype=np.float64)
        # A pose found within a window ends its transitions anywhere from its start to its time.
        self.pose_starts = self.pose_times.copy() if pose_starts is None else np.asarray(pose_starts, np.float64)
        self.loop = None  # a Loop when the action loops (set by build_action)
        # The pose markers by name -> frame, also those at no pose's end (to say so when one is asked for)
        self.marker_frames = {n: f / 1000 for f, n in (pose_names or {}).items()}
        self.cycles: list[Cycle] = []
        self.poses: list[Pose] = []
        if structure is None:
            self._build_cycles(cycle_starts or [], pose_names or {}, repeat_tolerance)
            for track in tracks:
                track.segment_pose = self._segment_poses(track)
        else:
            self._restore_cycles(structure)

    # -- structure -------------------------------------------------------------------------------------------
    def _build_cycles(self, cycle_starts: list[float], pose_names: dict, repeat_tolerance: float) -> None:
        bounds = np.asarray(sorted(cycle_starts), dtype=np.float64)
        # A pose ending exactly at a cycle marker is the last pose of the cycle before it.
        owner = np.searchsorted(bounds, self.pose_times - POSE_TIME_TOLERANCE, side="left")
        groups = [np.flatnonzero(owner == c) for c in np.unique(owner)]
        distinct: list[list[int]] = []  # pose-number lists of the first occurrence of each distinct cycle
        reps: dict[int, int] = {}
        for number, members in enumerate(groups):
            index = len(distinct)
            prev = self.cycles[-1] if self.cycles else None
            if prev is not None and self._repeats(distinct[prev.index], list(members), repeat_tolerance):
                index = prev.index
                reps[index] += 1
            else:
                distinct.append(list(members))
                reps[index] = 0
            cycle = Cycle(number=number, index=index, repetition=reps[index], action=self)
            for i, p in enumerate(members):
                pose = Pose(number=int(p), index=i, time=float(self.pose_times[p]), cycle=cycle,
                            start=float(self.pose_starts[p]))
                pose.name = next((n for f, n in pose_names.items()
                                  if pose.start - POSE_TIME_TOLERANCE <= f / 1000 <= pose.time + POSE_TIME_TOLERANCE),
                                 None)
                cycle.poses.append(pose)
                self.poses.append(pose)
            self.cycles.append(cycle)
        for cycle in self.cycles:
            cycle.repeated = reps[cycle.index] > 0

    def _restore_cycles(self, structure: dict) -> None:
        """Cycles and poses as recorded by `structure()` (the tracks' segments are set by the caller)."""
        for c in structure["cycles"]:
            self.cycles.append(Cycle(number=c["number"], index=c["index"], repetition=c["repetition"], action=self,
                                     repeated=c["repeated"]))
        for number, p in enumerate(structure["poses"]):
            cycle = self.cycles[p["cycle"]]
            pose = Pose(number=number, index=p["index"], time=p["time"], cycle=cycle, name=p["name"],
                        start=p.get("start", p["time"]))
            cycle.poses.append(pose)
            self.poses.append(pose)

    def structure(self) -> dict:
        """The hierarchy as plain data, so it can be stored with the motion and found again after edits that move
        keys (a succession staggers the key columns the poses were read from)."""
        return {
            "cycles": [dict(number=c.number, index=c.index, repetition=c.repetition, repeated=c.repeated)
                       for c in self.cycles],
            "poses": [dict(time=p.time, start=p.start, name=p.name, cycle=p.cycle.number, index=p.index)
                      for p in self.poses],
            "tracks": {t.dof.data_path: dict(keys=t.times[t.pose_keys].tolist(), segments=t.segment_pose.tolist(),
                                             dense=bool(t.dense)) for t in self.tracks},
        }

    def _repeats(self, first: list[int], other: list[int], tolerance: float) -> bool:
        """Does a cycle bring every DOF to the same end values as the cycle it would repeat?"""
        if len(first) != len(other):
            return False
        a = self.pose_times[first]
        b = self.pose_times[other]
        for track in self.tracks:
            ka = np.searchsorted(track.times, a + POSE_TIME_TOLERANCE, side="right") - 1
            kb = np.searchsorted(track.times, b + POSE_TIME_TOLERANCE, side="right") - 1
            va = track.values[np.clip(ka, 0, None)]
            vb = track.values[np.clip(kb, 0, None)]
            if np.any((ka < 0) != (kb < 0)) or np.abs(va - vb).max(initial=0.0) > tolerance:
                return False
        return True

    def label(self, cycle: int | None = None, pose: int | None = None, dof: int | None = None,
              repetition: int | None = None) -> str:
        parts = [self.name] + [str(x) for x in (cycle, pose, dof) if x is not None]
        if repetition is not None:
            parts.append(str(repetition))
        return "_".join(parts)

    def segment_poses(self, track: Track) -> np.ndarray:
        """(m-1,) per segment between pose keys: the pose number it ends at, or -1 for a hold.

        Worked out once when the action is built and carried along by the edits (a succession moves keys and
        splits holds off), so a later edit in the same script still sees the poses the animator made.
        """
        if track.segment_pose is not None and len(track.segment_pose) == max(len(track.pose_keys) - 1, 0):
            return track.segment_pose
        return self._segment_poses(track)

    def _segment_poses(self, track: Track) -> np.ndarray:
        p = track.pose_keys
        if len(p) < 2:
            return np.zeros(0, dtype=np.int64)
        flat = track.segment_is_flat(self.hold_tolerance if track.dense else 0.0)
        ends = track.times[p[1:]]
        idx = np.searchsorted(self.pose_times, ends - POSE_TIME_TOLERANCE)
        idx = np.clip(idx, 0, max(len(self.pose_times) - 1, 0))
        hit = ((ends >= self.pose_starts[idx] - POSE_TIME_TOLERANCE) &
               (ends <= self.pose_times[idx] + POSE_TIME_TOLERANCE)) if len(self.pose_times) else \
            np.zeros(len(ends), dtype=bool)
        return np.where(~flat & hit, idx, -1)

    def elements(self, track_index: int) -> list[TransitionElement]:
        """The transition elements of one track, in time order, with their holds."""
        track = self.tracks[track_index]
        seg = self.segment_poses(track)
        p = track.pose_keys
        out: list[TransitionElement] = []
        for s in np.flatnonzero(seg >= 0):
            hold_end = s + 1
            while hold_end < len(seg) and seg[hold_end] < 0:
                hold_end += 1
            hold = float(track.times[p[hold_end]] - track.times[p[s + 1]])
            out.append(TransitionElement(self, track_index, int(p[s]), int(p[s + 1]), self.poses[seg[s]], hold))
        return out

    def all_elements(self) -> list[TransitionElement]:
        return [e for i in range(len(self.tracks)) for e in self.elements(i)]

    def element_at(self, track_index: int, frame: float) -> TransitionElement | None:
        """The element active on a track at a frame (in its transition or its hold), or None."""
        for element in self.elements(track_index):
            if element.start <= frame <= element.start + element.duration + element.hold:
                return element
        return None

    def describe(self) -> list[str]:
        """The action's poses with their labels, for people."""
        loop = f", loops over frames {self.loop.start:g}-{self.loop.end:g} ({self.loop.reason})" if self.loop else ""
        lines = [f"action '{self.name}': {len(self.cycles)} cycle(s), {len(self.poses)} pose(s), "
                 f"{len(self.tracks)} DOF track(s){loop}"]
        for cycle in self.cycles:
            rep = f", repetition {cycle.repetition}" if cycle.repeated else ""
            lines.append(f"  cycle {cycle.label} (cycle {cycle.index}{rep})")
            for pose in cycle.poses:
                count = sum(int(np.sum(self.segment_poses(t) == pose.number)) for t in self.tracks)
                name = f" '{pose.name}'" if pose.name else ""
                frames = f"frames {pose.start:g}-{pose.time:g}" if pose.start is not None and \
                    pose.start < pose.time else f"frame {pose.time:g}"
                lines.append(f"    pose {pose.label}{name} at {frames}: sets {count} DOF(s)")
        return lines


# -- targets ---------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Target:
    """What an edit applies to: any level of the hierarchy, by label, narrowed to a bone set.

    `Target()` is the whole script; `Target.parse("wave_0")` cycle 0 of `wave` (all its repetitions);
    `Target.parse("wave_0_1_*_2")` pose 1 of its third repetition; `*` matches anything at its level.
    """

    action: str | None = None
    cycle: int | None = None
    pose: int | None = None
    dof: int | None = None
    repetition: int | None = None
    bones: frozenset[str] | None = None
    pose_names: frozenset[str] | None = None
    frames: tuple[tuple[float, float], ...] | None = None  # only transitions ending within one of these ranges
    key_frames: tuple[tuple[str, tuple[float, ...]], ...] | None = None  # (data path, frames): only the transitions
    # of a DOF's track whose own end key is at one of its frames (the keys selected on its curves)

    @staticmethod
    def parse(label: str, action_names: list[str] | None = None, bones=None) -> "Target":
        label = label.strip()
        bones = frozenset(bones) if bones is not None else None
        if not label or label == "*":
            return Target(bones=bones)
        names = sorted(action_names or [], key=len, reverse=True)
        action, rest = None, label
        for name in names:
            if label == name or label.startswith(name + "_"):
                action, rest = name, label[len(name) + 1:]
                break
        else:
            head, _, rest = label.partition("_")
            action = None if head == "*" else head
        fields: list[int | None] = []
        for part in [p for p in rest.split("_") if p != ""] if rest else []:
            if part == "*":
                fields.append(None)
            elif re.fullmatch(r"[0-9]+", part):  # ASCII digits only: int() reads other scripts' too
                fields.append(int(part))
            else:
                raise ValueError(f"'{label}' is not a label like wave_0_1_23: '{part}' is not a number")
        if len(fields) > 4:
            raise ValueError(f"'{label}' has too many parts (action_cycle_pose_dof_repetition)")
        fields += [None] * (4 - len(fields))
        return Target(action, fields[0], fields[1], fields[2], fields[3], bones)

    def matches_action(self, name: str) -> bool:
        """The target's action is this one: by its whole name, as Blender spells it (brackets, `*` or `?` in a name
        are its own characters: `Walk [v2]` is no pattern), or any action for `*` (None)."""
        return self.action is None or name == self.action

    def with_bones(self, bones) -> "Target":
        return dataclasses.replace(self, bones=frozenset(bones) if bones is not None else None)

    def in_time(self, frames=None, key_frames=None) -> "Target":
        """The target narrowed in time: to the transitions that end within one of the `frames` ranges ((first,
        last) pairs), and to those whose own end key is at one of their DOF's `key_frames` ({data path: frames}:
        the keys selected on its curves)."""
        return dataclasses.replace(
            self, frames=None if frames is None else tuple((float(a), float(b)) for a, b in frames),
            key_frames=None if key_frames is None else tuple(sorted(
                (path, tuple(sorted(map(float, f)))) for path, f in dict(key_frames).items())))

    def _within(self, pose) -> bool:
        if self.frames is None:
            return True
        eps = 1e-3
        return any(a - eps <= pose.time <= b + eps for a, b in self.frames)

    @staticmethod
    def _hits(times: np.ndarray, frames) -> np.ndarray:
        """(len(times),) which times are at one of the sorted `frames` (within a thousandth of a frame)."""
        keys = np.asarray(frames, dtype=np.float64)
        if not len(keys) or not len(times):
            return np.zeros(len(times), dtype=bool)
        i = np.clip(np.searchsorted(keys, times), 1, len(keys) - 1) if len(keys) > 1 else np.zeros(len(times), int)
        near = np.minimum(np.abs(keys[i] - times), np.abs(keys[np.maximum(i - 1, 0)] - times))
        return near <= 1e-3

    def _keyed_segments(self, action: Action, track: Track, keyed: dict) -> np.ndarray:
        """(segments,) the track's transitions whose own end key is one of its DOF's `key_frames` (a succession's
        delayed key too: it is where that joint's transition ends)."""
        frames = keyed.get(track.dof.data_path)
        p = track.pose_keys
        if frames is None or len(p) < 2:
            return np.zeros(max(len(p) - 1, 0), dtype=bool)
        return self._hits(track.times[p[1:]], frames)

    def _in_time(self, pose) -> bool:
        return self._within(pose)

    def track_mask(self, action: Action) -> np.ndarray:
        """(tracks,) which tracks the target reaches."""
        out = np.ones(len(action.tracks), dtype=bool)
        keyed = dict(self.key_frames) if self.key_frames is not None else None
        for i, track in enumerate(action.tracks):
            if self.dof is not None and track.dof.index != self.dof:
                out[i] = False
            elif self.bones is not None and track.dof.bone not in self.bones:
                out[i] = False
            elif keyed is not None and track.dof.data_path not in keyed:
                out[i] = False
        return out

    def pose_mask(self, action: Action) -> np.ndarray:
        """(poses,) which poses of the action the target reaches."""
        out = np.zeros(len(action.poses), dtype=bool)
        if not self.matches_action(action.name):
            return out
        for pose in action.poses:
            c = pose.cycle
            ok = (self.cycle is None or c.index == self.cycle) and (self.pose is None or pose.index == self.pose)
            ok = ok and (self.repetition is None or c.repetition == self.repetition)
            ok = ok and (self.pose_names is None or pose.name in self.pose_names)
            out[pose.number] = ok and self._in_time(pose)
        if self.key_frames is not None:  # poses with a selected key ending one of their transitions
            keyed, ended = dict(self.key_frames), np.zeros(len(action.poses), dtype=bool)
            for track in action.tracks:
                if track.dof.data_path in keyed:
                    seg = action.segment_poses(track)
                    chosen = seg[self._keyed_segments(action, track, keyed) & (seg >= 0)]
                    ended[chosen] = True
            out &= ended
        return out

    def segment_masks(self, action: Action) -> list[np.ndarray]:
        """Per track, (segments,) which transition segments the target reaches (holds never are)."""
        tracks_on = self.track_mask(action)
        poses_on = self.pose_mask(action)
        out = []
        keyed = dict(self.key_frames) if self.key_frames is not None else None
        for i, track in enumerate(action.tracks):
            seg = action.segment_poses(track)
            if not tracks_on[i] or not len(poses_on):
                out.append(np.zeros(len(seg), dtype=bool))
                continue
            mask = (seg >= 0) & poses_on[np.clip(seg, 0, None)]
            if keyed is not None:  # this DOF's own selected keys
                mask &= self._keyed_segments(action, track, keyed)
            out.append(mask)
        return out
