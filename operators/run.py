# SPDX-License-Identifier: GPL-3.0-or-later
"""Between the operators and the engine: read the action, apply edits, check, keep the original, write back.

Operators gather their properties into an `EditOptions` and call `apply_to_object`; batch jobs call it directly.
Nothing is written unless the edit changed something and every edited value is finite, so a neutral edit or a
failed one leaves the action bit-identical.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..aesthetic_edits.hierarchy import Target
from ..aesthetic_edits.properties import MovementProperty, Ramp, apply_edits
from ..aesthetic_edits.representation import LOOP_MODES, Script, build_action, recorded_structure
from . import fcurve_adapter as fa
from . import ik_arms, originals
from .contacts import with_contacts


KEY_POSE_MODES = ("AUTO", "KEYS", "DETECT")


@dataclass(frozen=True)
class EditOptions:
    label: str = ""  # the part of the action to edit, e.g. "Wave_0_1"; empty: all of it
    bones: frozenset[str] | None = None  # None: every bone
    key_poses: str = "AUTO"
    tolerance_deg: float = 4.0
    skip_unusable: bool = False
    loop: str = "AUTO"  # AUTO (a Cycles modifier, a cyclic action, or first and last poses equal), ON or OFF
    pose_window: float = 2.0  # frames: on keyed motion, key columns this close are one pose
    contacts: bool = True  # keep planted feet and the action's user-set contacts (edits/contacts.py)
    # Time scope (edit_ops.time_scope): only the transitions that end within these action frame ranges, (first,
    # last) or several such pairs (a repeated NLA strip), and/or only those of each DOF that end at a frame of its
    # own `key_frames` ({data path: action frames}, the keys selected on its curves).
    frames: tuple | None = None
    key_frames: dict | None = None

    def __post_init__(self) -> None:
        """Scripts build these directly: check every field as the operators' properties are checked, so bad input
        gets a message in words (ValueError) before anything is read."""
        if self.label is None:
            object.__setattr__(self, "label", "")
        if not isinstance(self.label, str):
            raise ValueError(f"the target label must be text like 'Wave_0_1', not {self.label!r}")
        if self.bones is not None:
            if isinstance(self.bones, str) or not all(isinstance(b, str) for b in self.bones):
                raise ValueError("bones must be a set of bone names (or None for every bone)")
            object.__setattr__(self, "bones", frozenset(self.bones))
        for name in ("skip_unusable", "contacts"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(f"{name} must be True or False, not {getattr(self, name)!r}")
        if self.key_poses not in KEY_POSE_MODES:
            raise ValueError(f"key_poses must be one of {', '.join(KEY_POSE_MODES)}, not {self.key_poses!r}")
        if self.loop not in LOOP_MODES:
            raise ValueError(f"loop must be one of {', '.join(LOOP_MODES)}, not {self.loop!r}")
        if self.frames is not None:
            object.__setattr__(self, "frames", _ranges(self.frames))
        if self.key_frames is not None:
            keyed = self.key_frames
            if not isinstance(keyed, dict) or not all(isinstance(k, str) for k in keyed):
                raise ValueError(f"key_frames must map F-curve data paths to frame numbers, not {keyed!r}")
            checked = {}
            for path, frames in keyed.items():
                frames = tuple(frames) if not isinstance(frames, (str, bytes)) else (None,)
                if not frames or not all(_finite(f) for f in frames):
                    raise ValueError(f"key_frames['{path}'] must be a non-empty list of frame numbers, not "
                                     f"{keyed[path]!r}")
                checked[path] = tuple(sorted(float(f) for f in frames))
            object.__setattr__(self, "key_frames", checked)
        for name, low, high in (("tolerance_deg", 0.1, 45.0), ("pose_window", 0.0, 24.0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or \
                    not low <= value <= high:
                raise ValueError(f"{name} must be a number from {low:g} to {high:g}, not {value!r}")


def _ranges(frames) -> tuple:
    """((first, last), ...) from one (first, last) pair or a list of them; a ValueError saying what is wrong."""
    pairs = [frames] if isinstance(frames, (tuple, list)) and len(frames) == 2 and all(_finite(f) for f in frames) \
        else frames
    try:
        pairs = [tuple(p) for p in pairs]
    except TypeError:
        pairs = None
    if pairs is None or not all(len(p) == 2 and all(_finite(f) for f in p) and p[0] <= p[1] for p in pairs):
        raise ValueError(f"frames must be a (first, last) pair of frame numbers, first <= last, or a list of them, "
                         f"not {frames!r}")
    return tuple((float(a), float(b)) for a, b in pairs)


def _finite(value) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float, np.floating, np.integer)) and \
        bool(np.isfinite(value))


@dataclass
class EditResult:
    changed: int
    written: list[str]
    notes: list[str]
    poses: int
    tension_set: int = 0  # transition elements whose tension this edit set
    rig: str = ""

    def summary(self, what: str) -> str:
        extra = f" ({'; '.join(self.notes)})" if self.notes else ""
        if not self.changed:  # the notes may say why (a loop that kept its length)
            return f"{what}: nothing to change{extra}"
        done = []
        if self.written:
            done.append(f"{len(self.written)} channel(s) edited")
        if self.tension_set:
            done.append(f"tension set on {self.tension_set} transition(s)")
        return f"{what}: {' and '.join(done)} over {self.poses} pose(s){extra}"


def summarise(what: str, results: list[EditResult]) -> str:
    """One report for edits of several rigs: each rig's summary, named."""
    if len(results) == 1:
        return results[0].summary(what)
    return f"{what} on {len(results)} rigs: " + "; ".join(
        f"{r.rig}: {r.summary('').lstrip(': ')}" for r in results)


def nla_message(obj) -> str | None:
    """What to do when the armature's motion lives only in NLA strips (no active action), or None."""
    ad = getattr(obj, "animation_data", None)
    if ad is None or ad.action is not None:
        return None
    if any(strip.action is not None for track in ad.nla_tracks for strip in track.strips):
        return (f"'{obj.name}' has its motion in NLA strips only: select a strip in the NLA Editor and press Tab "
                "(tweak mode) to edit its action")
    return None


@dataclass
class PendingEdit:
    """An edit computed and checked on one rig but not yet written (see `prepare`); `commit` writes it."""

    obj: object
    mapping: object
    action: object
    changed: list
    tension_set: int
    notes: list[str]
    options: EditOptions
    old_end: float
    tolerance: float
    built_structure: dict | None = None  # with prepare(record=True): the pose structure before the edits ran

    def commit(self, keep: bool = True) -> EditResult:
        """Write the edit. With `keep` off (the edit stack recomputing from its own original) no original is kept
        and no fingerprint recorded: the stack does both once, after its last entry."""
        obj, mapping, action = self.obj, self.mapping, self.action
        poses = len(action.poses)
        if not self.changed and not self.tension_set:
            return EditResult(0, [], self.notes, poses, rig=obj.name)
        notes = list(self.notes)
        if keep:
            originals.keep(mapping, notes)
        written = fa.write(mapping)
        fa.write_structure(mapping.action, recorded_structure(action, self.options.key_poses, self.tolerance,
                                                              self.options.pose_window, mapping.markers),
                           mapping.slot)
        if keep:
            originals.record(mapping)
        obj.update_tag(refresh={'OBJECT'})
        end = max((float(t.times[-1]) for t in mapping.representation.tracks), default=self.old_end)
        if end > self.old_end + 1e-6:
            notes += _end_notes(obj, self.old_end, end)
        return EditResult(len(self.changed) + int(self.tension_set > 0), written, notes, poses, self.tension_set,
                          obj.name)


def _end_notes(obj, old_end: float, end: float) -> list[str]:
    """Notes (and the NLA strip's longer range) when the edit moved the action's end later, in scene time."""
    notes = []
    strip = fa.tweaked_strip(obj)
    scene_end, where = end, "motion"
    if strip is not None:
        if strip.action_frame_end < old_end - 1e-3:  # the strip plays part of the action only: leave it so
            notes.append(f"the NLA strip '{strip.name}' plays action frames {strip.action_frame_start:g}-"
                         f"{strip.action_frame_end:g} only; the keys now run to action frame {end:.1f}")
            return notes
        if end > strip.action_frame_end:
            track = next((t for t in obj.animation_data.nla_tracks if strip in t.strips.values()), None)
            later = [(s, s.frame_start, s.frame_end) for s in (track.strips if track else [])
                     if s.frame_start >= strip.frame_end]
            before = dict(action_frame_start=strip.action_frame_start, action_frame_end=strip.action_frame_end,
                          frame_start=strip.frame_start, frame_end=strip.frame_end)
            strip.action_frame_end = end  # Blender moves the strip's end too, with its scale and repeats
            if track is not None:  # kept with the original, so Restore Original puts the strips back
                originals.remember_strips(obj, track, strip, before, {
                    s.name: (start, stop) for s, start, stop in later if s.frame_start != start})
            notes.append(f"the NLA strip '{strip.name}' now plays action frames {strip.action_frame_start:g}-"
                         f"{strip.action_frame_end:.1f}, to scene frame {strip.frame_end:.1f}")
            moved = [s.name for s, start, _ in later if s.frame_start != start]
            if moved:  # Blender makes room on the track rather than overlapping strips
                notes.append(f"the strips after it on track '{track.name}' moved later to make room: "
                             f"{', '.join(moved)}")
        scene_end, where = strip.frame_end, "strip's motion"  # scene time, after the strip's scale and repeats
    scene = obj.users_scene[0] if obj.users_scene else None
    if scene is not None and scene_end > scene.frame_end:
        notes.append(f"the {where} now runs to frame {scene_end:.1f}, past the scene's end ({scene.frame_end})")
    return notes


def prepare(obj, edits: list[MovementProperty], options: EditOptions,
            progress: Callable[[float], None] | None = None, *, mapping=None, structure: dict | None = None,
            record: bool = False) -> PendingEdit:
    """Read the object's assigned action and apply the edits to it in memory, checking everything that can go wrong.
    Raises fa.MappingError or ValueError; nothing in Blender is changed until `commit`.

    For a live edit (operators/live.py): `mapping` is a mapping read earlier whose tracks were put back as read (it
    is used instead of reading again), `structure` a pose structure to use instead of the action's recorded one,
    and with `record` the returned edit's `built_structure` is the structure found before the edits ran."""
    step = progress or (lambda fraction: None)
    message = nla_message(obj)
    if message:
        raise fa.MappingError(message)
    if mapping is None:
        mapping = fa.read(obj, skip_unusable=options.skip_unusable, bones=options.bones)
    step(0.25)
    rep = mapping.representation
    if options.bones is not None:
        unknown = sorted(set(options.bones) - set(rep.skeleton.names))
        if unknown:
            raise fa.MappingError(f"No bones named {', '.join(unknown[:5])} on '{obj.name}'")
        if not set(options.bones) & set(rep.animated_bones()):
            raise fa.MappingError("None of the chosen bones is animated in action "
                                  f"'{mapping.action.name}'" + "".join(f" ({n})" for n in mapping.notes))
    tolerance = np.radians(options.tolerance_deg)
    loop, loop_range, loop_reason = options.loop, None, None
    hint = fa.loop_hint(mapping) if options.loop != "OFF" else None
    if hint is not None:  # Blender says it loops: Auto is On, over the action's own range if it has one
        loop, (loop_range, loop_reason) = "ON", hint
    action = build_action(mapping.action.name, rep, mapping.markers, key_poses=options.key_poses,
                          tolerance=tolerance, structure=structure if structure is not None else
                          fa.read_structure(mapping.action, mapping.slot),
                          pose_window=options.pose_window, loop=loop, loop_range=loop_range, loop_reason=loop_reason)
    built = recorded_structure(action, options.key_poses, tolerance, options.pose_window,
                               mapping.markers) if record else None
    step(0.4)
    target = Target.parse(options.label, [action.name], options.bones)
    if target.action is not None and not target.matches_action(action.name):
        raise ValueError(f"'{options.label}' names action '{target.action}', but the action is '{action.name}'")
    if target.dof is not None and not any(t.dof.index == target.dof for t in rep.tracks):
        raise ValueError(f"'{options.label}' names DOF {target.dof}, but '{action.name}' has DOFs 0 to "
                         f"{len(rep.tracks) - 1}")
    if options.label and not target.pose_mask(action).any():
        raise ValueError(f"'{options.label}' matches no pose of '{action.name}' "
                         f"({len(action.poses)} poses, labels like {action.poses[0].label if action.poses else '-'})")
    if options.frames is not None or options.key_frames is not None:
        target = target.in_time(options.frames, options.key_frames)
        if not target.pose_mask(action).any():
            ends = (f"{', '.join(f'{p.time:g}' for p in action.poses[:8])}{' ...' if len(action.poses) > 8 else ''}")
            if options.frames is None and options.key_frames is not None:
                # (a selected key at a pose's frame can still end no transition: its channel holds through there)
                raise ValueError(f"no transition of '{action.name}' ends at the selected keys: each edits its "
                                 "channel's transitions that end at a key selected on that channel, and the channels "
                                 "with selected keys hold there or are inside a move (select keys where a channel "
                                 f"stops moving; the action's poses end at frames {ends})")
            where = ("within action frames " + ", ".join(f"{a:g}-{b:g}" for a, b in options.frames)
                     if options.frames else "within the chosen frames")
            raise ValueError(f"no pose of '{action.name}' ends {where}: nothing to edit there "
                             f"(its poses end at frames {ends})")
    for edit in edits:
        check_ramps(edit, action, target)
    old_end = max(float(t.times[-1]) for t in rep.tracks)
    tension_before = [t.tension.copy() for t in rep.tracks]
    edits = [ik_arms.with_ik_arms(edit, obj, rep) for edit in edits]  # extent on IK arms measures Blender's pose
    edits = with_contacts(edits, mapping.action, options.contacts, mapping.notes)
    reports = apply_edits(Script([action]), [(edit, target) for edit in edits])
    step(0.75)
    changed = [t for t in rep.tracks if t.keys_changed()]
    fa.check_writable(changed)  # values, times and handles: finite and storable as float32
    tension_set = 0
    if any(r.edit == "tension" and r.tracks_changed for r in reports):
        for before, track in zip(tension_before, rep.tracks):
            now = track.tension
            if len(now) == len(before):
                tension_set += int(np.sum(~((now == before) | (np.isnan(now) & np.isnan(before)))))
            else:
                tension_set += int(np.sum(~np.isnan(now)))
    notes = mapping.notes + [n for r in reports for n in r.notes]
    return PendingEdit(obj, mapping, action, changed, tension_set, notes, options, old_end, tolerance, built)


def check_ramps(edit: MovementProperty, action, target) -> None:
    """A ramp over repetitions needs at least two targeted cycles (repetitions) to ramp over: refuse it otherwise,
    rather than quietly using only its start value."""
    for name, value in edit.values.items():
        if not isinstance(value, Ramp) or value.over != "repetition" or value.start == value.end:
            continue
        cycles = {p.cycle.number for p, on in zip(action.poses, target.pose_mask(action)) if on}
        if len(cycles) < 2:
            raise ValueError(f"Ramp Over Repetitions needs at least two cycles to ramp over, but the target reaches "
                             f"{'one' if cycles else 'no'} cycle of '{action.name}' (cycles start at pose markers "
                             "named 'cycle'); ramp Over Poses or Over Time instead")


def apply_to_object(obj, edits: list[MovementProperty], options: EditOptions,
                    progress: Callable[[float], None] | None = None) -> EditResult:
    """Apply edits to the object's assigned action. Raises fa.MappingError or ValueError; then nothing changed.

    `progress`, if given, is called with the fraction done (reading, finding poses, editing, writing)."""
    result = prepare(obj, edits, options, progress).commit()
    if progress is not None:
        progress(1.0)
    return result
