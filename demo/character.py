# SPDX-License-Identifier: GPL-3.0-or-later
"""An embedded default character and the paper's three source animations (Neff & Fiume 2003, section 5).

Everything is built in code, nothing is loaded from files. Blender side only (needs ``bpy``); not shipped in the
extension.

The character "Aesthete"
------------------------
A humanoid armature in metres, 1.75 m tall, Z up, facing -Y (Blender's front view looks at its face), rest pose a
T-pose with the arms out along +-X; ``.L`` bones are on +X (the character's own left)::

    root (on the floor, points +Y)
    └─ hips ─ spine ─ chest ─ neck ─ head                 (connected chain, all pointing up)
       │              └─ shoulder.L ─ upper_arm.L ─ forearm.L ─ hand.L (shoulder not connected)
       │              └─ shoulder.R ─ ...
       └─ thigh.L ─ shin.L ─ foot.L ─ toe.L             (thigh not connected; rest connected)
       └─ thigh.R ─ ...

Bone axes (local Y always runs head to tail). The rolls follow one rule: **a positive rotation about a bone's local
X moves its tail towards its local +Z**, and +Z was chosen so that this is the joint's natural bend:

* Spine chain (hips, spine, chest, neck, head): X = world +X, Z = world -Y (forward). +X bends forward (bow,
  nod), local Y twists (+Y turns the front towards the character's left, +X world), +Z tilts sideways towards the
  character's right (-X world).
* Legs (thigh, shin, foot, toe): X = world +X on both sides. Positive X is a "forward pitch" in world terms, as for
  the spine: +X on **shin bends the knee** (the shin's tail goes backwards, +Y); +X on thigh swings the leg
  *backwards* (hip extension; hip flexion, leg forward, is negative); +X on foot/toe points the toes down.
  A hips pitch of +a is undone on the legs by -a on both thighs.
* Arms (shoulder, upper_arm, forearm, hand): Z = world -Y (forward) on both sides, so X = world -Z on ``.L`` and
  world +Z on ``.R``. +X on **forearm bends the elbow** (the hand comes forward, as in a hug, both sides); +X on
  upper_arm swings the arm forward. Local Z raises/lowers the arm in the T-pose plane: on ``.L`` +Z raises,
  on ``.R`` +Z lowers (mirror rule). "Arms down by the sides" is about -80 deg (L) / +80 deg (R) about Z.
* Mirror rule: the ``.R`` rotation mirroring a ``.L`` (or a centre bone's) quaternion (w, x, y, z) is
  (w, x, -y, -z); ``mirror_pose`` does it.

All pose bones use rotation_mode 'QUATERNION'.

Euler triples given to ``key_pose_sequence`` are in degrees, order 'XYZ' (Blender's: X applied first, then Y, then
Z, R = Rz @ Ry @ Rx). For an arm, (swing_forward, twist, raise) therefore means "swing forward in the T-pose
plane, then raise/lower about the forward axis".

Animations
----------
``make_bow``, ``make_twist`` and ``make_twitch`` rebuild the paper's results (section 5) at 24 fps. Every pose
keys every bone except ``root`` (``ANIMATED_BONES``), so all curves have keys on the same frames (the key columns
are the poses); Twist and Twitch also key ``hips`` location. Each maker assigns its action to the character, sets
scene.render.fps = 24 and the scene frame range to the action's. Action names are Blender's: "Bow", or "Bow.001"
when a "Bow" already exists.

Pose markers: Bow has "rest" 1, "bow" 25, "gesture" 61 (holds at 37 and 80 are unmarked). Twist has one "cycle"
marker on each repetition's first frame (its twist_left key); the twist_right keys are not marked, so that no two
markers share a frame. Twitch marks every pose: "open" 1, "tilt_right" 14, "tilt_left" 28, "tilt_right" 42,
"tilt_left" 56, "open" 73.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

import bpy
import numpy as np
from mathutils import Euler, Vector

from .session import compat

__all__ = [
    "ANIMATED_BONES",
    "BONE_NAMES",
    "FPS",
    "add_pose_markers",
    "arm_rotation",
    "build_default_character",
    "key_pose_sequence",
    "make_bow",
    "make_twist",
    "make_twitch",
    "mirror_pose",
    "neutral_pose",
    "new_action",
]

FPS = 24

# (name, head, tail, parent, connected, z_axis_hint) for the centre and the .L side; .R is mirrored in x.
_FORWARD = (0.0, -1.0, 0.0)
_BACK = (0.0, 1.0, 0.0)
_UP = (0.0, 0.0, 1.0)
_BONES = (
    ("root", (0.0, 0.0, 0.0), (0.0, 0.25, 0.0), None, False, _UP),
    ("hips", (0.0, 0.0, 0.95), (0.0, 0.0, 1.07), "root", False, _FORWARD),
    ("spine", (0.0, 0.0, 1.07), (0.0, 0.0, 1.25), "hips", True, _FORWARD),
    ("chest", (0.0, 0.0, 1.25), (0.0, 0.0, 1.45), "spine", True, _FORWARD),
    ("neck", (0.0, 0.0, 1.45), (0.0, 0.0, 1.55), "chest", True, _FORWARD),
    ("head", (0.0, 0.0, 1.55), (0.0, 0.0, 1.75), "neck", True, _FORWARD),
    ("shoulder.L", (0.02, 0.0, 1.41), (0.17, 0.0, 1.43), "chest", False, _FORWARD),
    ("upper_arm.L", (0.17, 0.0, 1.43), (0.46, 0.0, 1.43), "shoulder.L", True, _FORWARD),
    ("forearm.L", (0.46, 0.0, 1.43), (0.71, 0.0, 1.43), "upper_arm.L", True, _FORWARD),
    ("hand.L", (0.71, 0.0, 1.43), (0.90, 0.0, 1.43), "forearm.L", True, _FORWARD),
    ("thigh.L", (0.09, 0.0, 0.92), (0.09, 0.0, 0.50), "hips", False, _BACK),
    ("shin.L", (0.09, 0.0, 0.50), (0.09, 0.0, 0.08), "thigh.L", True, _BACK),
    # foot and toe: z hint is world X x bone direction, which keeps local X on world +X
    ("foot.L", (0.09, 0.0, 0.08), (0.09, -0.12, 0.02), "shin.L", True, None),
    ("toe.L", (0.09, -0.12, 0.02), (0.09, -0.19, 0.02), "foot.L", True, None),
)


def _mirror_name(name: str) -> str:
    if name.endswith(".L"):
        return name[:-2] + ".R"
    if name.endswith(".R"):
        return name[:-2] + ".L"
    return name


def _bone_table():
    rows = []
    for name, head, tail, parent, connected, zhint in _BONES:
        rows.append((name, head, tail, parent, connected, zhint))
    for name, head, tail, parent, connected, zhint in _BONES:
        if name.endswith(".L"):
            def mx(v):
                return (-v[0], v[1], v[2])
            rows.append((_mirror_name(name), mx(head), mx(tail), _mirror_name(parent), connected,
                         None if zhint is None else mx(zhint)))
    return rows


BONE_NAMES = tuple(row[0] for row in _bone_table())
ANIMATED_BONES = tuple(n for n in BONE_NAMES if n != "root")


def build_default_character(name: str = "Aesthete") -> bpy.types.Object:
    """Build the default armature (see the module docstring), link it to the active collection, select it and
    make it active. Returns the armature object, in object mode."""
    context = bpy.context
    arm = bpy.data.armatures.new(name)
    arm.display_type = 'OCTAHEDRAL'
    obj = bpy.data.objects.new(name, arm)
    obj.show_in_front = True
    collection = context.collection or context.scene.collection
    collection.objects.link(obj)
    view_layer = context.view_layer
    for other in list(context.selected_objects):
        other.select_set(False)
    view_layer.objects.active = obj
    obj.select_set(True)

    previous_mode = obj.mode
    bpy.ops.object.mode_set(mode='EDIT')
    try:
        ebones = arm.edit_bones
        for bname, head, tail, parent, connected, zhint in _bone_table():
            eb = ebones.new(bname)
            eb.head = head
            eb.tail = tail
            y = (Vector(tail) - Vector(head)).normalized()
            z = Vector(zhint) if zhint is not None else Vector((1.0, 0.0, 0.0)).cross(y)
            eb.align_roll(z)
            if parent is not None:
                eb.parent = ebones[parent]
                eb.use_connect = connected
            eb.use_deform = bname != "root"
    finally:
        bpy.ops.object.mode_set(mode='OBJECT' if previous_mode == 'EDIT' else previous_mode)

    for pb in obj.pose.bones:
        pb.rotation_mode = 'QUATERNION'
    return obj


def _slot_for(obj, action):
    ad = obj.animation_data
    if ad is not None and ad.action == action and ad.action_slot is not None:
        return ad.action_slot
    for slot in action.slots:
        if slot.target_id_type == 'OBJECT':
            return slot
    return action.slots.new(id_type='OBJECT', name=obj.name)


def _channelbag(obj, action):
    slot = _slot_for(obj, action)
    if len(action.layers) == 0:
        action.layers.new("Layer")
    layer = action.layers[0]
    if len(layer.strips) == 0:
        layer.strips.new(type='KEYFRAME')
    return layer.strips[0].channelbag(slot, ensure=True)


def new_action(obj: bpy.types.Object, name: str) -> bpy.types.Action:
    """A new slotted action (one layer, one keyframe strip, one channelbag for an OBJECT slot named after obj),
    assigned to obj with its slot set explicitly."""
    act = bpy.data.actions.new(name)
    slot = act.slots.new(id_type='OBJECT', name=obj.name)
    act.layers.new("Layer").strips.new(type='KEYFRAME').channelbag(slot, ensure=True)
    if obj.animation_data is None:
        obj.animation_data_create()
    obj.animation_data.action = act
    obj.animation_data.action_slot = slot
    return act


def _enum_value(prop: str, identifier: str) -> int:
    return bpy.types.Keyframe.bl_rna.properties[prop].enum_items[identifier].value


def _as_quaternion(rotation) -> np.ndarray:
    r = tuple(float(v) for v in rotation)
    if len(r) == 4:
        q = np.array(r, dtype=np.float64)
    elif len(r) == 3:
        q = np.array(tuple(Euler(tuple(math.radians(a) for a in r), 'XYZ').to_quaternion()), dtype=np.float64)
    else:
        raise ValueError(f"rotation must be a quaternion (w, x, y, z) or an XYZ Euler triple in degrees: {rotation!r}")
    n = np.linalg.norm(q)
    if not np.isfinite(n) or n < 1e-12:
        raise ValueError(f"degenerate rotation {rotation!r}")
    return q / n


def _write_curve(fc, frames: np.ndarray, values: np.ndarray, interp: int, handle: int) -> None:
    kps = fc.keyframe_points
    if len(kps):
        kps.clear()
    n = len(frames)
    kps.add(n)
    co = np.empty(2 * n, dtype=np.float32)
    co[0::2] = frames
    co[1::2] = values
    kps.foreach_set('co', co)
    kps.foreach_set('handle_left', co)
    kps.foreach_set('handle_right', co)
    kps.foreach_set('interpolation', np.full(n, interp, dtype=np.int32))
    kps.foreach_set('handle_left_type', np.full(n, handle, dtype=np.int32))
    kps.foreach_set('handle_right_type', np.full(n, handle, dtype=np.int32))
    fc.update()


def _key_columns(keys, size, convert, default, continuity):
    """frames (n,), {bone: (n, size)} with hold-previous semantics."""
    merged: dict[float, dict] = {}
    for frame, pose in keys:
        merged.setdefault(float(frame), {}).update(pose)
    frames = np.array(sorted(merged), dtype=np.float64)
    bones: list[str] = []
    for f in frames:
        for b in merged[f]:
            if b not in bones:
                bones.append(b)
    columns = {}
    for b in bones:
        vals = np.empty((len(frames), size), dtype=np.float64)
        prev = np.array(default, dtype=np.float64)
        for i, f in enumerate(frames):
            if b in merged[f]:
                v = convert(merged[f][b])
                if continuity and float(np.dot(v, prev)) < 0.0:
                    v = -v
                prev = v
            vals[i] = prev
        columns[b] = vals
    return frames, columns


def key_pose_sequence(obj: bpy.types.Object, action: bpy.types.Action,
                      keys: Sequence[tuple[float, Mapping[str, Sequence[float]]]],
                      interpolation: str = 'BEZIER',
                      locations: Sequence[tuple[float, Mapping[str, Sequence[float]]]] | None = None):
    """Key a sequence of poses into ``action`` (in obj's slot of it).

    ``keys``: list of ``(frame, {bone_name: rotation})``; a rotation is a quaternion (w, x, y, z) or an XYZ Euler
    triple in degrees. Every bone mentioned anywhere gets the 4 ``pose.bones["NAME"].rotation_quaternion`` curves
    (group = bone name) with a key at *every* listed frame: a bone not mentioned at a frame holds its previous
    value there (the rest/identity before its first mention). Quaternions are normalised and their sign kept
    continuous from key to key. Existing keys on those curves are replaced.

    ``locations`` (optional): the same shape with (x, y, z) bone-local locations, keyed on
    ``pose.bones["NAME"].location`` with the same hold-previous rule (zero before the first mention).

    Handles are AUTO_CLAMPED, interpolation as given. Keys are written in bulk (foreach_set). Returns the list of
    F-curves written.
    """
    missing = {b for _, pose in list(keys) + list(locations or ()) for b in pose} - set(obj.pose.bones.keys())
    if missing:
        raise KeyError(f"no such pose bones on {obj.name}: {sorted(missing)}")
    cb = _channelbag(obj, action)
    interp = _enum_value('interpolation', interpolation)
    handle = _enum_value('handle_left_type', 'AUTO_CLAMPED')
    written = []

    existing = {(fc.data_path, fc.array_index): fc for fc in cb.fcurves}

    def emit(frames, columns, prop, size):
        for bone, vals in columns.items():
            path = f'pose.bones["{bone}"].{prop}'
            for i in range(size):
                fc = existing.get((path, i))
                if fc is None:
                    fc = compat().new_fcurve(cb, path, i, bone)
                _write_curve(fc, frames, vals[:, i], interp, handle)
                written.append(fc)

    frames, columns = _key_columns(keys, 4, _as_quaternion, (1.0, 0.0, 0.0, 0.0), True)
    for bone in columns:
        obj.pose.bones[bone].rotation_mode = 'QUATERNION'
    emit(frames, columns, 'rotation_quaternion', 4)
    if locations:
        lframes, lcolumns = _key_columns(locations, 3, lambda v: np.array(v, dtype=np.float64), (0.0, 0.0, 0.0),
                                         False)
        emit(lframes, lcolumns, 'location', 3)
    return written


def add_pose_markers(action: bpy.types.Action, markers: Mapping[float, str] | Iterable[tuple[float, str]]):
    """Add pose markers ``{frame: name}`` (or ``[(frame, name), ...]``) to the action; returns them."""
    items = markers.items() if isinstance(markers, Mapping) else markers
    out = []
    for frame, name in items:
        m = action.pose_markers.new(name)
        m.frame = round(frame)
        out.append(m)
    return out


# --------------------------------------------------------------------------------------------------- poses
def _quat(rotation) -> tuple:
    return tuple(_as_quaternion(rotation))


def arm_rotation(down: float, forward: float = 0.0, side: str = ".L") -> tuple:
    """Quaternion for an upper arm (or shoulder) that is first lowered ``down`` degrees from the T-pose in the
    frontal plane (90 = hanging, negative raises), then swung ``forward`` degrees in the sagittal plane (about the
    body's left-right axis; negative swings back). Unlike an XYZ Euler with a big X, this keeps the elbow hinge
    across the body, so forearm +X flexion brings the hand forward."""
    q = _quat(Euler((0.0, math.radians(-forward), math.radians(-down)), 'ZYX').to_quaternion())
    if side == ".R":
        w, x, y, z = q
        q = (w, x, -y, -z)
    return q


def mirror_pose(pose: Mapping[str, Sequence[float]]) -> dict[str, tuple]:
    """Left/right mirror of a pose: ``.L`` <-> ``.R`` and (w, x, y, z) -> (w, x, -y, -z) (Euler input accepted)."""
    out = {}
    for bone, rot in pose.items():
        w, x, y, z = _quat(rot)
        out[_mirror_name(bone)] = (w, x, -y, -z)
    return out


def _sym(pose: Mapping[str, Sequence[float]]) -> dict[str, tuple]:
    """Complete a pose given for the centre and the .L side with the mirrored .R side."""
    out = {b: _quat(r) for b, r in pose.items()}
    for b, q in mirror_pose({b: r for b, r in pose.items() if b.endswith(".L")}).items():
        out.setdefault(b, q)
    return out


def _full(pose: Mapping[str, Sequence[float]]) -> dict[str, tuple]:
    """Every animated bone: identity unless given."""
    out = {b: (1.0, 0.0, 0.0, 0.0) for b in ANIMATED_BONES}
    out.update({b: _quat(r) for b, r in pose.items()})
    return out


def neutral_pose() -> dict[str, tuple]:
    """Relaxed standing pose, arms down by the sides (every animated bone)."""
    return _full(_sym({
        "shoulder.L": (0, 0, -6),
        "upper_arm.L": arm_rotation(78, 6),
        "forearm.L": (14, 0, 0),
        "hand.L": (0, 0, 0),
    }))


def _set_fps(scene) -> None:
    scene.render.fps = FPS
    scene.render.fps_base = 1.0


def _set_range(scene, frames) -> None:
    scene.frame_start = int(min(frames))
    scene.frame_end = int(max(frames))


def make_bow(obj: bpy.types.Object) -> bpy.types.Action:
    """The paper's bow: rest (arms down) at 1, bowed forward at 25 held to 37, upright gesture up and off to the
    right at 61 held to 80. Pose markers "rest", "bow", "gesture"."""
    scene = bpy.context.scene
    _set_fps(scene)
    rest = neutral_pose()
    bow = dict(rest)
    bow.update(_sym({
        "hips": (24, 0, 0),
        "thigh.L": (-24, 0, 0),          # keep the legs vertical under the pitched pelvis
        "spine": (16, 0, 0),
        "chest": (14, 0, 0),
        "neck": (10, 0, 0),
        "head": (6, 0, 0),
        "shoulder.L": (4, 0, -8),
        "upper_arm.L": arm_rotation(82, 48),  # hang: swing forward about as much as the chest pitched
        "forearm.L": (16, 0, 0),
        "hand.L": (6, 0, 0),
    }))
    gesture = dict(rest)
    gesture.update({
        "hips": _quat((0, -4, 0)),
        "spine": _quat((-2, -8, 2)),
        "chest": _quat((-5, -10, 3)),
        "neck": _quat((0, -6, 0)),
        "head": _quat((-12, -14, -4)),   # look up and to the right
        "shoulder.R": _quat((0, 0, -12)),
        "upper_arm.R": _quat((28, 0, -38)),  # up and off to the right, a little forward
        "forearm.R": _quat((22, 0, 0)),
        "hand.R": _quat((0, 0, -18)),
        "upper_arm.L": arm_rotation(79, 2),
        "forearm.L": _quat((20, 0, 0)),
        "thigh.R": _quat((0, 0, 4)),
        "thigh.L": _quat((0, 0, -2)),
    })
    keys = [(1, rest), (25, bow), (37, bow), (61, gesture), (80, gesture)]
    act = new_action(obj, "Bow")
    key_pose_sequence(obj, act, keys)
    add_pose_markers(act, {1: "rest", 25: "bow", 61: "gesture"})
    _set_range(scene, [1, 80])
    return act


def _twist_left() -> tuple[dict, dict]:
    pose = neutral_pose()
    pose.update({
        "hips": _quat((0, 26, 0)),           # pelvis turned to the character's left
        "spine": _quat((-4, -16, 0)),         # a slight lean back
        "chest": _quat((-2, -22, 0)),         # shoulders counter-rotate
        "neck": _quat((0, 6, 0)),
        "head": _quat((0, 8, 0)),
        "thigh.L": _quat((-24, 0, 0)), "shin.L": _quat((40, 0, 0)), "foot.L": _quat((-16, 0, 0)),
        "thigh.R": _quat((-12, 0, 0)), "shin.R": _quat((24, 0, 0)), "foot.R": _quat((-12, 0, 0)),
        "shoulder.L": _quat((0, 0, -4)), "shoulder.R": mirror_pose({"shoulder.L": (0, 0, -4)})["shoulder.R"],
        # arms bent at the elbows, swinging against the shoulders
        # elbows bent out at the sides, fists at waist height, swinging against the shoulders
        "upper_arm.L": arm_rotation(66, 22), "forearm.L": _quat((92, 0, 0)), "hand.L": _quat((0, 0, 0)),
        "upper_arm.R": arm_rotation(70, -12, ".R"), "forearm.R": _quat((84, 0, 0)), "hand.R": _quat((0, 0, 0)),
    })
    loc = {"hips": (0.0, -0.035, 0.0)}       # hips bone local Y is world up: drop into the bent knees
    return pose, loc


def make_twist(obj: bpy.types.Object, repetitions: int = 6, frames_per_pose: int = 8) -> bpy.types.Action:
    """"The Twist": twist_left / twist_right cycled ``repetitions`` times, ``frames_per_pose`` frames per pose,
    ending back on twist_left. A pose marker "cycle" at each repetition's first frame (the two pose names are not
    marked: one marker per frame keeps marker lookups unambiguous)."""
    scene = bpy.context.scene
    _set_fps(scene)
    left, left_loc = _twist_left()
    right = mirror_pose(left)
    right_loc = {b: (-x, y, z) for b, (x, y, z) in left_loc.items()}
    keys, locs, cycles = [], [], []
    frame = 1
    for _ in range(repetitions):
        cycles.append(frame)
        keys.append((frame, left))
        locs.append((frame, left_loc))
        frame += frames_per_pose
        keys.append((frame, right))
        locs.append((frame, right_loc))
        frame += frames_per_pose
    keys.append((frame, left))
    locs.append((frame, left_loc))
    act = new_action(obj, "Twist")
    key_pose_sequence(obj, act, keys, locations=locs)
    add_pose_markers(act, [(f, "cycle") for f in cycles])
    _set_range(scene, [1, frame])
    return act


def _tilt_right() -> tuple[dict, dict]:
    pose = neutral_pose()
    pose.update({
        "hips": _quat((0, 0, -8)),            # pelvis sways against the lean
        "thigh.L": _quat((0, 0, -12)), "shin.L": _quat((6, 0, 0)),
        "thigh.R": _quat((-6, 0, -4)), "shin.R": _quat((14, 0, 0)), "foot.R": _quat((-8, 0, 0)),
        "spine": _quat((0, 4, 16)),            # torso tilts towards the character's right (-X)
        "chest": _quat((0, 6, 18)),
        "neck": _quat((0, 0, 4)),
        "head": _quat((0, 0, -10)),
        "shoulder.L": _quat((0, 0, 12)), "upper_arm.L": _quat((10, 0, 42)), "forearm.L": _quat((20, 0, 0)),
        "hand.L": _quat((0, 0, 10)),
        "shoulder.R": _quat((0, 0, 4)), "upper_arm.R": _quat((18, 0, 14)), "forearm.R": _quat((30, 0, 0)),
        "hand.R": _quat((0, 0, 10)),
    })
    return pose, {"hips": (0.06, 0.0, 0.0)}   # weight shifts to the character's left


def make_twitch(obj: bpy.types.Object) -> bpy.types.Action:
    """A broad tilting dance (the source of the paper's "twitch"): torso tilting side to side with the arms
    swinging wide, 6 poses over 3 s. Pose markers on every pose ("open", "tilt_right", "tilt_left", ...)."""
    scene = bpy.context.scene
    _set_fps(scene)
    open_pose = neutral_pose()
    open_pose.update(_sym({"upper_arm.L": (8, 0, -40), "forearm.L": (20, 0, 0), "shoulder.L": (0, 0, 0)}))
    right, right_loc = _tilt_right()
    left = mirror_pose(right)
    left_loc = {b: (-x, y, z) for b, (x, y, z) in right_loc.items()}
    zero = {"hips": (0.0, 0.0, 0.0)}
    seq = [(1, "open", open_pose, zero), (14, "tilt_right", right, right_loc), (28, "tilt_left", left, left_loc),
           (42, "tilt_right", right, right_loc), (56, "tilt_left", left, left_loc), (73, "open", open_pose, zero)]
    act = new_action(obj, "Twitch")
    key_pose_sequence(obj, act, [(f, p) for f, _, p, _ in seq], locations=[(f, loc) for f, _, _, loc in seq])
    add_pose_markers(act, [(f, n) for f, n, _, _ in seq])
    _set_range(scene, [1, 73])
    return act
