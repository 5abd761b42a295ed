# SPDX-License-Identifier: GPL-3.0-or-later
"""The aesthetic edit operators: `aesthetic.succession`, `.amplitude`, `.extent`, `.tension`, `.restore_original`.

Public, stable names for scripts and batch jobs. Each acts on the selected pose bones of the active armature (or all
bones with `only_selected=False`), runs headless with a context override, reports bad input and cancels with nothing
changed. The edit itself is the engine's; these classes only gather options.
"""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, StringProperty

from ..aesthetic_edits.edits import Amplitude, Extent, Succession, Tension
from ..aesthetic_edits.limbs import ArmChain
from ..aesthetic_edits.properties import Ramp
from ..aesthetic_edits.skeleton import side_of
from . import fcurve_adapter as fa
from . import originals
from .run import EditOptions, apply_to_object

_RAMP_ITEMS = (
    ('NONE', "Constant", "The same intensity everywhere"),
    ('REPETITION', "Over Repetitions", "Ramp from the value to 'Ramp To' over the cycle repetitions"),
    ('POSE', "Over Poses", "Ramp over the targeted poses in order"),
    ('TIME', "Over Time", "Ramp linearly in time"),
)
_KEY_POSE_ITEMS = (
    ('AUTO', "Auto", "Every key is a pose, except on dense (baked, mocap) curves, where key poses are found"),
    ('KEYS', "Every Key", "Every key column is a pose"),
    ('DETECT', "Find Key Poses", "Find key poses within the tolerance, keep the rest as in-between detail"),
)


def _armature(context):
    obj = context.active_object
    return obj if obj is not None and obj.type == 'ARMATURE' else None


class _AestheticEdit:
    """Shared properties and the execute path of the edit operators."""

    bl_options = {'REGISTER', 'UNDO'}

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
    skip_unusable: BoolProperty(name="Skip Unusable Channels", default=False,
                                description="Leave F-curves of missing bones or inactive rotation modes alone "
                                            "instead of stopping")
    contacts: BoolProperty(name="Keep Contacts", default=True,
                           description="Keep planted feet (and contacts set on the action) where they were: moves "
                                       "the limbs an edit disturbed, and the hips where a leg cannot reach")

    @classmethod
    def poll(cls, context):
        obj = _armature(context)
        if obj is None:
            cls.poll_message_set("Select an armature")
            return False
        if obj.animation_data is None or obj.animation_data.action is None:
            cls.poll_message_set("The armature has no action")
            return False
        return True

    def make_edit(self):
        raise NotImplementedError

    def intensity(self, start: float, end: float):
        return start if self.ramp == 'NONE' else Ramp(start, end, self.ramp.lower())

    def execute(self, context):
        obj = _armature(context)
        bones = None
        if self.only_selected:
            selected = getattr(context, "selected_pose_bones", None)
            if selected is None:
                selected = [pb for pb in obj.pose.bones if pb.select]
            bones = frozenset(pb.name for pb in selected if pb.id_data == obj)
            if not bones:
                self.report({'ERROR'}, "No pose bones selected: select bones or turn off Only Selected")
                return {'CANCELLED'}
        options = EditOptions(self.target, bones, self.key_poses, self.tolerance, self.skip_unusable, self.contacts)
        wm = context.window_manager
        wm.progress_begin(0, 100)  # long edits on dense actions show the cursor's progress
        try:
            result = apply_to_object(obj, [self.make_edit()], options, progress=lambda f: wm.progress_update(100 * f))
        except (fa.MappingError, ValueError, KeyError) as error:
            self.report({'ERROR'}, str(error).strip("'\""))
            return {'CANCELLED'}
        finally:
            wm.progress_end()
        self.report({'INFO'}, result.summary(self.bl_label))
        return {'FINISHED'}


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
            offset = ("per_pose", [float(x) for x in self.offsets.replace(";", ",").split(",") if x.strip()])
        return _SuccessionByPose(direction=self.direction, offset=offset, root=self.root)


class _SuccessionByPose(Succession):
    """Succession whose offsets may be listed per targeted pose, in order (the paper's bow: 0.2 s, then 0.3 s)."""

    def __init__(self, **values):
        offset = values.get("offset")
        self._listed = None
        if isinstance(offset, tuple) and offset and offset[0] == "per_pose":
            self._listed = offset[1]
            values["offset"] = 0.0
        super().__init__(**values)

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
                self.values["offset"] = {p: v for p, v in zip(chosen, values)}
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
    include_location: BoolProperty(name="Include Location", default=False,
                                   description="Scale location channels too (rotations only by default)")

    def make_edit(self):
        return Amplitude(factor=self.intensity(self.factor, self.factor_to), reference=self.reference or "AVERAGE",
                         channels="ROTATION_LOCATION" if self.include_location else "ROTATION")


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
        chains = None
        if self.arm_chains.strip():
            chains = []
            for i, part in enumerate(p for p in self.arm_chains.split(";") if p.strip()):
                names = [n.strip() for n in part.split(",") if n.strip()]
                if len(names) not in (2, 3):
                    raise ValueError(f"arm chain '{part.strip()}' needs 'upper, forearm[, hand]'")
                chains.append(ArmChain(side=side_of(names[0]) or str(i), upper=names[0], fore=names[1],
                                       hand=names[2] if len(names) == 3 else None))
        return Extent(method=self.method, factor=self.intensity(self.factor, self.factor_to), chains=chains)


class AESTHETIC_OT_tension(_AestheticEdit, bpy.types.Operator):
    """Set the tension of the transitions (relaxed 0 to stiff 1), used by the simulate pass"""

    bl_idname = "aesthetic.tension"
    bl_label = "Tension"

    value: FloatProperty(name="Tension", default=0.5, min=0.0, max=1.0, description="0 relaxed, 1 stiff")
    value_to: FloatProperty(name="Ramp To", default=0.5, min=0.0, max=1.0)

    def make_edit(self):
        return Tension(value=self.intensity(self.value, self.value_to))


class AESTHETIC_OT_restore_original(bpy.types.Operator):
    """Put back the action slot's keys exactly as they were before its first aesthetic edit"""

    bl_idname = "aesthetic.restore_original"
    bl_label = "Restore Original"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        obj = _armature(context)
        if obj is None or obj.animation_data is None or obj.animation_data.action is None:
            cls.poll_message_set("Select an armature with an action")
            return False
        return True

    def execute(self, context):
        try:
            action, notes = originals.restore(_armature(context))
        except fa.MappingError as error:
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}
        extra = f" ({'; '.join(notes)})" if notes else ""
        self.report({'WARNING'} if notes else {'INFO'}, f"Restored the original keys of '{action.name}'{extra}")
        return {'FINISHED'}


classes = (
    AESTHETIC_OT_succession,
    AESTHETIC_OT_amplitude,
    AESTHETIC_OT_extent,
    AESTHETIC_OT_tension,
    AESTHETIC_OT_restore_original,
)
