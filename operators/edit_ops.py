# SPDX-License-Identifier: GPL-3.0-or-later
"""The aesthetic edit operators: `aesthetic.succession`, `.amplitude`, `.extent`, `.tension`, `.restore_original`.

Public, stable names for scripts and batch jobs. Each acts on the selected pose bones (or all bones with
`only_selected=False`) of the active armature and of every other armature with selected pose bones (multi-object pose
mode), runs headless with a context override, reports bad input and cancels with nothing changed on any rig. The
edit itself is the engine's; these classes only gather options.
"""

import re

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, StringProperty

from ..aesthetic_edits.edits import Amplitude, Extent, Succession, Tension
from ..aesthetic_edits.limbs import parse_arm_chains
from ..aesthetic_edits.properties import Ramp
from . import compat
from . import fcurve_adapter as fa
from . import originals, preferences, profile
from .run import EditOptions, nla_message, prepare, summarise

_RAMP_ITEMS = (
    ('NONE', "Constant", "The same intensity everywhere"),
    ('REPETITION', "Over Repetitions", "Ramp from the value to 'Ramp To' over the cycle repetitions"),
    ('POSE', "Over Poses", "Ramp over the targeted poses in order"),
    ('TIME', "Over Time", "Ramp linearly in time"),
)
_LOOP_ITEMS = (
    ('AUTO', "Auto", "Loop when an F-curve has a Cycles modifier, the action is Cyclic Animation, or its first and "
                     "last poses are equal within the key pose tolerance"),
    ('ON', "On", "The action loops: its first and last pose are one pose, and a succession keeps its length"),
    ('OFF', "Off", "The action does not loop"),
)
_KEY_POSE_ITEMS = (
    ('AUTO', "Auto", "Every key is a pose, except on dense (baked, mocap) curves, where key poses are found"),
    ('KEYS', "Every Key", "Every key column is a pose"),
    ('DETECT', "Find Key Poses", "Find key poses within the tolerance, keep the rest as in-between detail"),
)

_TIME_ITEMS = (
    ('ACTION', "Whole Action", "Every transition of the action (within the label target, if one is given)"),
    ('PREVIEW', "Preview Range", "The transitions that end within the scene's preview range when it is on (the "
                                 "whole action when it is off)"),
    ('SELECTED_KEYS', "Selected Keys", "The transitions that end at a key selected in the Graph Editor or Dope "
                                       "Sheet (on the edited bones' curves)"),
)


def property_definitions(cls) -> dict:
    """An operator class's property definitions (bpy.props deferred calls) by name, its bases' first: what the
    slide operators and the edit stack's entries are made of. This module has no `from __future__ import
    annotations`, so they are the definitions themselves, never text to evaluate."""
    out = {}
    for klass in reversed(cls.__mro__):
        for name, definition in (vars(klass).get("__annotations__") or {}).items():
            if hasattr(definition, "function") and hasattr(definition, "keywords"):
                out[name] = definition
    return out


def _armature(context):
    obj = context.active_object
    return obj if obj is not None and obj.type == 'ARMATURE' else None


def rigs_of(context, only_selected: bool = True) -> list[tuple[object, frozenset[str] | None]]:
    """The armatures an edit acts on, the active one first, with the bones to edit on each (None: every bone).

    In multi-object pose mode the selected pose bones span several rigs: each rig with selected bones is edited,
    with its own action; with `only_selected` off, the active rig is edited even without selected bones."""
    obj = _armature(context)
    if obj is None:
        return []
    selected = getattr(context, "selected_pose_bones", None)
    if selected is None:
        selected = [pb for pb in obj.pose.bones if compat.pose_bone_selected(pb)]
    chosen: dict = {obj: set()}
    for pb in selected:
        rig = pb.id_data
        if rig is not None and rig.type == 'ARMATURE':
            chosen.setdefault(rig, set()).add(pb.name)
    if only_selected:
        return [(rig, frozenset(bones)) for rig, bones in chosen.items() if bones]
    return [(rig, None) for rig in chosen]


def edit_options(props, bones: frozenset[str] | None, obj=None, scope: dict | None = None) -> EditOptions:
    """The run options from an edit operator's properties (the operator's own, or a live session's values with the
    same names): the one place they are gathered, so every property reaches the edit the same way. The time scope
    is read from `obj` (its scene's preview range, its selected keys) unless given as `scope` (see `time_scope`)."""
    if scope is None:
        scope = time_scope(obj, props.time_scope, bones) if obj is not None else {}
    return EditOptions(props.target, bones, props.key_poses, props.tolerance, props.skip_unusable, loop=props.loop,
                       pose_window=props.pose_window, contacts=props.contacts, **scope)


def time_scope(obj, scope: str, bones: frozenset[str] | None) -> dict:
    """The `EditOptions` fields that narrow an edit in time: {} for the whole action; the preview range in action
    frames (through a tweaked NLA strip's mapping: one range per repetition, reversal followed) when the scene has
    one on; per F-curve path, the frames of the keys selected on the edited bones' curves. Raises fa.MappingError
    when Selected Keys finds none, or the preview range misses the tweaked strip."""
    if scope == 'PREVIEW':
        scene = bpy.context.scene
        if scene is None or not scene.use_preview_range:
            return {}
        ranges = fa.action_intervals(obj, scene.frame_preview_start, scene.frame_preview_end)
        if not ranges:
            raise fa.MappingError(f"The preview range (frames {scene.frame_preview_start}-"
                                  f"{scene.frame_preview_end}) misses the NLA strip '{fa.tweaked_strip(obj).name}' "
                                  "being edited: nothing of it plays there")
        return {"frames": tuple(ranges)}
    if scope == 'SELECTED_KEYS':
        keys = fa.selected_key_frames(obj, bones)
        if not keys:
            raise fa.MappingError(f"No keys of '{obj.name}' are selected"
                                  f"{' on the selected bones' if bones is not None else ''}: select keys in the "
                                  "Graph Editor or Dope Sheet, or edit the Whole Action")
        return {"key_frames": {path: tuple(float(f) for f in frames) for path, frames in keys.items()}}
    return {}


class _AestheticEdit:
    """Shared properties and the execute path of the edit operators."""

    bl_options = {'REGISTER', 'UNDO'}
    records_last = False  # its stack entry goes where the stage order puts it (a slider's goes last)

    only_selected: BoolProperty(name="Only Selected", default=True,
                                description="Edit the selected pose bones only (otherwise every animated bone)")
    target: StringProperty(name="Target", default="",
                           description="Part of the action to edit by label: empty for all of it, Wave_0 for a "
                                       "cycle, Wave_0_1 for a pose, Wave_0_1_23 for one element; * matches any")
    ramp: EnumProperty(name="Ramp", items=_RAMP_ITEMS, default='NONE',
                       description="Vary the intensity over the sequence")
    key_poses: EnumProperty(name="Key Poses", items=_KEY_POSE_ITEMS, default='AUTO')
    tolerance: FloatProperty(name="Key Pose Tolerance", default=4.0, min=0.1, max=45.0, subtype='NONE',
                             description="Degrees a straight blend between found key poses may deviate")
    loop: EnumProperty(name="Loop", items=_LOOP_ITEMS, default='AUTO',
                       description="Edit the action as a loop, so it stays closed and keeps its length")
    pose_window: FloatProperty(name="Pose Window", default=2.0, min=0.0, max=24.0,
                               description="Frames: on keyed motion, key columns this close are one pose (an "
                                           "animator's overlap); dense motion finds its key poses instead")
    skip_unusable: BoolProperty(name="Skip Unusable Channels", default=False,
                                description="Leave F-curves of missing bones or inactive rotation modes alone "
                                            "instead of stopping")
    time_scope: EnumProperty(name="Time", items=_TIME_ITEMS, default='ACTION',
                             description="Which transitions in time the edit reaches")
    contacts: BoolProperty(name="Keep Contacts", default=True,
                           description="Keep planted feet (and contacts set on the action) where they were: moves "
                                       "the limbs an edit disturbed, and the hips where a leg cannot reach")

    @classmethod
    def poll(cls, context):
        obj = _armature(context)
        if obj is None:
            cls.poll_message_set("Select an armature")
            return False
        message = nla_message(obj)
        if message:
            cls.poll_message_set(message)
            return False
        if obj.animation_data is None or obj.animation_data.action is None:
            cls.poll_message_set("The armature has no action")
            return False
        message = fa.read_only_message(obj, obj.animation_data.action)
        if message:
            cls.poll_message_set(message)
            return False
        return True

    def invoke(self, context, event):
        """From the interface (the panel, the F3 search): the preferences' defaults, then the edit."""
        preferences.apply_defaults(self, preferences.get(context))
        return self.execute(context)

    def make_edit(self):
        raise NotImplementedError

    def intensity(self, start: float, end: float):
        return start if self.ramp == 'NONE' else Ramp(start, end, self.ramp.lower())

    def rigs(self, context) -> list[tuple[object, frozenset[str] | None]]:
        return rigs_of(context, self.only_selected)

    def execute(self, context):
        rigs = self.rigs(context)
        if not rigs:
            self.report({'ERROR'}, "No pose bones selected: select bones or turn off Only Selected")
            return {'CANCELLED'}
        shared = {}
        for rig, _ in rigs:
            ad = rig.animation_data
            key = (ad.action, ad.action_slot_handle) if ad is not None and ad.action is not None else None
            if key is not None and key in shared:
                self.report({'ERROR'}, f"'{shared[key]}' and '{rig.name}' play the same action "
                                       f"'{ad.action.name}': select bones on only one of them")
                return {'CANCELLED'}
            shared[key] = rig.name
        from . import stack as edit_stack  # (stack imports this module)

        wm = context.window_manager
        wm.progress_begin(0, 100)  # long edits on dense actions show the cursor's progress
        pending = []
        recorders = [edit_stack.Recorder(rig) for rig, _ in rigs]  # before any write: the stacks' bases
        try:
            for n, (rig, bones) in enumerate(rigs):  # every rig is checked before any is written
                edit = edit_for(self, rig)
                options = edit_options(self, bones, rig)
                try:
                    pending.append(prepare(rig, [edit], options,
                                           progress=lambda f: wm.progress_update(100 * (n + f) / len(rigs))))
                except (fa.MappingError, ValueError, KeyError) as error:
                    error.rig = rig.name if len(rigs) > 1 else None
                    raise
            results = [p.commit() for p in pending]
        except (fa.MappingError, ValueError, KeyError) as error:
            for recorder in recorders:
                recorder.discard()
            self.report({'ERROR'}, message_of(error))
            return {'CANCELLED'}
        finally:
            wm.progress_end()
        edit = edit_stack.edit_of(self)
        values = {name: getattr(self, name) for name in edit_stack.parameter_names(edit)}
        for recorder, (_, bones), p, result in zip(recorders, rigs, pending, results):  # each rig's own entry
            result.notes += recorder.commit(edit, values, bones, bool(result.changed), p.mapping,
                                            scope=edit_stack.recorded_scope(p.options, self.time_scope),
                                            last=self.records_last)
        self.report({'INFO'}, summarise(self.bl_label, results))
        return {'FINISHED'}


class _Overlay:
    """An operator's values with some replaced: what `make_edit` reads."""

    def __init__(self, op, values: dict) -> None:
        self._op, self._values = op, values

    def __getattr__(self, name):
        return self._values[name] if name in self._values else getattr(self._op, name)


def edit_for(op, obj):
    """The engine edit an operator's values make on this rig: the rig's own root joint and arm chains
    (operators/profile.py) where the operator names none."""
    own = {name: getattr(op, name) for name in ("root", "arm_chains") if hasattr(op, name)}
    values = profile.overrides(obj, own)
    if values == own:
        return op.make_edit()
    return type(op).make_edit(_Overlay(op, values))


def _linked(rig) -> str | None:
    """Why the rig's action cannot be written (linked from a library, an override), or None."""
    action = rig.animation_data.action if rig.animation_data is not None else None
    return fa.read_only_message(rig, action) if action is not None else None


def message_of(error: Exception) -> str:
    """The error's message as written: a KeyError's str() adds quotes around it, other errors keep their own."""
    text = error.args[0] if isinstance(error, KeyError) and error.args else str(error)
    rig = getattr(error, "rig", None)
    return f"{rig}: {text}" if rig else str(text)


def parse_offsets(text: str) -> list[float]:
    """The Per-Pose Offsets field: seconds separated by ',' or ';'. Checked like the Offset field (see
    `_SuccessionByPose`)."""
    values = []
    for part in text.replace(";", ",").split(","):
        part = part.strip()
        if not part:
            continue
        # Plain decimal numbers only: Python's float() also reads '1_0' as 10 and non-ASCII digits.
        if not _NUMBER.fullmatch(part):
            raise ValueError(f"Per-Pose Offsets: '{part}' is not a number of seconds (give e.g. '0.2, 0.3')")
        values.append(float(part))
    return values


_NUMBER = re.compile(r"[+-]?(?:(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|nan|inf|infinity)",
                     re.IGNORECASE)  # nan and inf are read, so the Offset field's checks can say what is wrong


class AESTHETIC_OT_succession(_AestheticEdit, bpy.types.Operator):
    """Spread each transition's start through the joint hierarchy (forward: from the hips out; reverse: in)"""

    bl_idname = "aesthetic.succession"
    bl_label = "Succession"

    direction: EnumProperty(name="Direction", default='FORWARD', items=(
        ('FORWARD', "Forward", "From the root of the selection out to the limbs"),
        ('REVERSE', "Reverse", "From the extremities in to the root")))
    offset: FloatProperty(name="Offset", default=0.1, min=-2.0, max=2.0, soft_min=0.0, soft_max=0.5, unit='TIME',
                          subtype='TIME_ABSOLUTE', step=1, description="Seconds between one joint and the next")
    offset_to: FloatProperty(name="Ramp To", default=0.0, min=-2.0, max=2.0, unit='TIME',
                             subtype='TIME_ABSOLUTE', step=1)
    offsets: StringProperty(name="Per-Pose Offsets", default="",
                            description="Seconds per targeted pose in order, e.g. '0.2, 0.3' (overrides Offset)")
    root: StringProperty(name="Root Joint", default="", description="Joint the succession starts from")

    def make_edit(self):
        offset = self.intensity(self.offset, self.offset_to)
        if self.offsets.strip():
            offset = ("per_pose", parse_offsets(self.offsets))
        return _SuccessionByPose(direction=self.direction, offset=offset, root=self.root)


class _SuccessionByPose(Succession):
    """Succession whose offsets may be listed per targeted pose, in order (the paper's bow: 0.2 s, then 0.3 s)."""

    copy_on_write = True  # Succession's own apply does the writing

    def __init__(self, **values):
        offset = values.get("offset")
        self._listed = None
        if isinstance(offset, tuple) and offset and offset[0] == "per_pose":
            self._listed = [self._check_offset(v) for v in offset[1]]
            values["offset"] = 0.0
        super().__init__(**values)

    @classmethod
    def _check_offset(cls, value):
        """Each listed offset is checked as the Offset field is (finite, within the parameter's limits)."""
        try:
            return cls.offset_parameter().check(value)
        except (TypeError, ValueError) as error:
            raise ValueError(f"Per-Pose Offsets: {error}") from None

    @classmethod
    def offset_parameter(cls):
        return next(p for p in cls.parameters if p.name == "offset")

    def is_neutral(self) -> bool:
        if self._listed is not None:
            return all(v == 0 for v in self._listed)
        return super().is_neutral()

    def apply(self, script, target):
        if self._listed is not None:
            for action in script.actions:
                chosen = [p.number for p, on in zip(action.poses, target.pose_mask(action)) if on]
                if len(self._listed) not in (1, len(chosen)):
                    raise ValueError(f"{len(self._listed)} per-pose offsets given for {len(chosen)} targeted poses")
                values = self._listed * len(chosen) if len(self._listed) == 1 else self._listed
                self.values["offset"] = self.offset_parameter().check(dict(zip(chosen, values)))
        return super().apply(script, target)


class AESTHETIC_OT_amplitude(_AestheticEdit, bpy.types.Operator):
    """Scale the joint ranges of the motion about the inter-pose averages or a reference pose"""

    bl_idname = "aesthetic.amplitude"
    bl_label = "Amplitude"

    factor: FloatProperty(name="Factor", default=1.0, min=0.0, max=10.0, soft_max=3.0, step=5,
                          description="1 no change, less than 1 smaller, more than 1 larger")
    factor_to: FloatProperty(name="Ramp To", default=1.0, min=0.0, max=10.0, soft_max=3.0, step=5)
    reference: StringProperty(name="Reference", default="AVERAGE",
                              description="AVERAGE (inter-pose averages), REST (the rest pose) or a pose marker name")
    channels: EnumProperty(name="Channels", default='ROTATION', items=(
        ('ROTATION', "Rotation", "Scale the rotation channels only"),
        ('ROTATION_LOCATION', "Rotation & Location", "Scale the location channels too"),
        ('ALL', "All", "Scale every channel: rotations, locations and scales")))

    def make_edit(self):
        return Amplitude(factor=self.intensity(self.factor, self.factor_to), reference=self.reference or "AVERAGE",
                         channels=self.channels)


class AESTHETIC_OT_extent(_AestheticEdit, bpy.types.Operator):
    """Bring the arms' movement nearer the body or farther out into space"""

    bl_idname = "aesthetic.extent"
    bl_label = "Extent"

    method: EnumProperty(name="Method", default='SHOULDER', items=(
        ('SHOULDER', "Shoulder", "Blend the arm poses with arms held down by the torso"),
        ('REACH', "Reach", "Scale the average hand-to-shoulder distance, keeping each pose's offset")))
    factor: FloatProperty(name="Factor", default=1.0, min=0.0, max=5.0, soft_max=2.0, step=5,
                          description="1 no change, less than 1 nearer, more than 1 farther")
    factor_to: FloatProperty(name="Ramp To", default=1.0, min=0.0, max=5.0, soft_max=2.0, step=5)
    arm_chains: StringProperty(name="Arm Chains", default="",
                               description="Override the arms found by name: 'upper, forearm, hand' per arm, arms "
                                           "separated by ';' (hand optional), e.g. 'Arm.L, Elbow.L, Wrist.L'")

    def make_edit(self):
        return Extent(method=self.method, factor=self.intensity(self.factor, self.factor_to),
                      arm_chains=parse_arm_chains(self.arm_chains) or None)


class AESTHETIC_OT_tension(_AestheticEdit, bpy.types.Operator):
    """Set the tension of the transitions (relaxed 0 to stiff 1), used by the simulate pass"""

    bl_idname = "aesthetic.tension"
    bl_label = "Tension"

    value: FloatProperty(name="Tension", default=0.5, min=0.0, max=1.0, description="0 relaxed, 1 stiff")
    value_to: FloatProperty(name="Ramp To", default=0.5, min=0.0, max=1.0)

    def make_edit(self):
        return Tension(value=self.intensity(self.value, self.value_to))


class AESTHETIC_OT_restore_original(bpy.types.Operator):
    """Put back the action slot's keys exactly as they were before its first aesthetic edit and clear its edit
    stack (Revert), on every rig an edit would edit (the active one and those with selected pose bones)"""

    bl_idname = "aesthetic.restore_original"
    bl_label = "Restore Original"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        rigs = [rig for rig, _ in rigs_of(context, only_selected=False)]
        if not rigs:
            cls.poll_message_set("Select an armature with an action")
            return False
        from . import stack as edit_stack

        reasons = [_linked(rig) or (None if edit_stack.inherited_original(rig) else originals.nothing_to_restore(rig))
                   for rig in rigs]
        if any(reason is None for reason in reasons):
            return True
        cls.poll_message_set(reasons[0] if len(rigs) == 1 else
                             "; ".join(f"{rig.name}: {reason}" for rig, reason in zip(rigs, reasons)))
        return False

    def execute(self, context):
        from . import stack as edit_stack

        rigs = [rig for rig, _ in rigs_of(context, only_selected=False)]
        for rig in rigs:  # a copied action's stack takes its own copy of the original first
            if edit_stack.inherited_original(rig):
                edit_stack.own_stack(rig.animation_data.action, rig.animation_data.action_slot)
        plans, skipped, seen = [], [], set()
        try:  # every rig is checked before any is written
            for rig in rigs:
                ad = rig.animation_data
                key = (ad.action, ad.action_slot_handle) if ad is not None and ad.action is not None else None
                if key is not None and key in seen:
                    continue  # the same slot played by two rigs: restored once
                seen.add(key)
                try:
                    plans.append((rig, originals.plan_restore(rig)))
                except originals.NothingToRestore as why:
                    skipped.append((rig, str(why)))
                except fa.MappingError as error:
                    raise fa.MappingError(f"{rig.name}: {error}" if len(rigs) > 1 else str(error)) from None
        except fa.MappingError as error:
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}
        if not plans:
            self.report({'ERROR'}, "; ".join(f"{rig.name}: {why}" if len(rigs) > 1 else why for rig, why in skipped))
            return {'CANCELLED'}
        done = [(rig, plan.action, plan.commit()) for rig, plan in plans]
        warn = any(notes for *_, notes in done) or bool(skipped)
        if len(rigs) == 1:
            rig, action, notes = done[0]
            extra = f" ({'; '.join(notes)})" if notes else ""
            text = f"Restored the original keys of '{action.name}'{extra}"
        else:
            parts = [f"{rig.name}: restored the original keys of '{action.name}'"
                     + (f" ({'; '.join(notes)})" if notes else "") for rig, action, notes in done]
            parts += [f"{rig.name}: not restored, {why[0].lower()}{why[1:]}" for rig, why in skipped]
            text = f"Restore Original on {len(rigs)} rigs: " + "; ".join(parts)
        self.report({'WARNING'} if warn else {'INFO'}, text)
        return {'FINISHED'}


classes = (
    AESTHETIC_OT_succession,
    AESTHETIC_OT_amplitude,
    AESTHETIC_OT_extent,
    AESTHETIC_OT_tension,
    AESTHETIC_OT_restore_original,
)
