# SPDX-License-Identifier: GPL-3.0-or-later
"""`aesthetic.simulate`: the simulate pass (paper, section 4.4) over the assigned action, baked into a new action
`<action> [simulated]`. The original action, its keys and its edit stack are never touched.

mujoco is imported only when the operator runs (or polls), so the rest of the extension works without it.
"""


import functools
import importlib.util
import time

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

from . import compat
from . import fcurve_adapter as fa
from . import originals
from . import sim_rig, sim_rigify

SUFFIX = " [simulated]"
SOURCE_PROP = "aesthetic_simulated_from"


@functools.lru_cache(maxsize=1)
def _mujoco_found() -> bool:
    return importlib.util.find_spec("mujoco") is not None  # looked up once: the sidebar asks on every redraw


def mujoco_missing() -> str | None:
    """Why the simulate pass cannot run here (None if it can)."""
    if not _mujoco_found():
        return "MuJoCo is not installed in Blender's Python: the simulate pass needs the 'mujoco' package"
    return None


def unavailable(context) -> str | None:
    """Why `aesthetic.simulate` cannot run in this context, or None."""
    missing = mujoco_missing()
    if missing:
        return missing
    obj = context.active_object
    if obj is None or obj.type != 'ARMATURE':
        return "Select an armature"
    if obj.animation_data is None or obj.animation_data.action is None:
        return "The armature has no action"
    return fa.read_only_message(obj, obj.animation_data.action)


def _euler_order_to_quat(values: np.ndarray, order: str) -> np.ndarray:
    from ..sim import quat as Q

    q = Q.about_axis("XYZ".index(order[0]), values[:, "XYZ".index(order[0])])
    for axis in order[1:]:
        a = "XYZ".index(axis)
        q = Q.multiply(Q.about_axis(a, values[:, a]), q)
    return q


def channel_values(mode: str, q: np.ndarray) -> tuple[str, np.ndarray, object]:
    """(property, values (F, c), values -> quaternions) to write the rotations `q` (F, 4) in a rotation mode."""
    from mathutils import Quaternion

    from ..sim import quat as Q

    if mode == 'QUATERNION':
        return "rotation_quaternion", Q.continuous(q), Q.normalised
    if mode == 'AXIS_ANGLE':
        rows = []
        for row in Q.continuous(q):
            axis, angle = Quaternion(row).to_axis_angle()
            rows.append((angle, *axis))
        vals = np.array(rows)

        def to_q(v):
            return Q.exp(v[:, 1:] / np.maximum(np.linalg.norm(v[:, 1:], axis=1, keepdims=True), 1e-12) * v[:, :1])
        return "rotation_axis_angle", vals, to_q
    rows, prev = [], None
    for row in q:
        e = Quaternion(row).to_euler(mode) if prev is None else Quaternion(row).to_euler(mode, prev)
        rows.append(tuple(e))
        prev = e
    return "rotation_euler", np.array(rows), lambda v: _euler_order_to_quat(v, mode)


BAKED_PROP = "aesthetic_simulated_keys"  # on a baked action: the fingerprint of the keys the last bake wrote


def baked_action(obj, action, notes: list[str] | None = None):
    """The action to bake into: the earlier bake of this action (named after it and marked), synced again to the
    original's curves, else a new copy; the kept originals, tension and edit stack are not copied. A bake that was
    edited by hand since it was made is first kept as `<bake> [hand edits]` (said in `notes`)."""
    name = action.name + SUFFIX
    target = bpy.data.actions.get(name)
    slot = obj.animation_data.action_slot
    if target is None or target.get(SOURCE_PROP) != action.name or target.library is not None:
        target = action.copy()
        target.name = name  # Blender adds .001 when a foreign action has the name: the report says which it is
        target.use_fake_user = False
    else:
        cb = fa.channelbag_for_slot(target, slot)
        recorded = target.get(BAKED_PROP, "")
        if cb is not None and recorded and fa.fingerprint(cb) != recorded:
            kept = originals.plain_copy(target, f"{target.name} [hand edits]")
            if notes is not None:
                notes.append(f"'{target.name}' was changed by hand since it was baked: kept as '{kept.name}'")
    for key in [k for k in target.keys() if k.startswith("aesthetic_")]:
        del target[key]
    stacks = compat.registered_group(target, "aesthetic_stack")  # the bake is no edit of the original's
    if stacks is not None:
        stacks.stacks.clear()
        stacks.outcome = ""
    target[SOURCE_PROP] = action.name
    src = fa.channelbag_for_slot(action, slot)
    dst = fa.channelbag_for_slot(target, slot)
    fa.copy_channelbag(src, dst)
    return target, dst


def _record_bake(obj, target) -> None:
    cb = fa.channelbag_for_slot(target, obj.animation_data.action_slot)
    if cb is not None:
        target[BAKED_PROP] = fa.fingerprint(cb)


class AESTHETIC_OT_simulate(bpy.types.Operator):
    """Run the simulate pass (tension actuators, gravity compensation) over the action and bake the result into a
    new action '<action> [simulated]'; the original is left untouched"""

    bl_idname = "aesthetic.simulate"
    bl_label = "Simulate Pass"
    bl_options = {'REGISTER', 'UNDO'}

    rate: IntProperty(name="Simulation Rate", default=1000, min=100, max=10000, subtype='NONE',
                      description="Physics steps per second (independent of the scene's frame rate)")
    substeps: IntProperty(name="Substeps", default=4, min=1, max=50,
                          description="Physics steps per control step: gains and set points change every control "
                                      "step")
    tension_scale: FloatProperty(name="Tension Scale", default=1.0, min=0.0, max=4.0,
                                 description="Multiplies every transition element's tension (clipped to 0..1)")
    root_mode: EnumProperty(name="Root", items=(
        ('PINNED', "Pinned", "The topmost simulated bone follows its keys; the rest is simulated"),
        ('STANDING', "Standing", "On a ground plane, held by the reactive balance controller")), default='PINNED')
    frame_start: IntProperty(name="Start", default=0, description="First frame (0 with End 0: the action's range)")
    frame_end: IntProperty(name="End", default=0, description="Last frame (0: the action's range)")
    bones: StringProperty(name="Bones", default="",
                          description="Bones to simulate, comma separated (empty: the deforming bones the action "
                                      "moves)")
    character_mass: FloatProperty(name="Character Mass", default=70.0, min=1.0, max=1000.0, unit='MASS')
    gravity_compensation: BoolProperty(name="Gravity Compensation", default=True)
    preroll: FloatProperty(name="Preroll", default=0.5, min=0.0, max=5.0, unit='TIME_ABSOLUTE',
                           description="Seconds of settling into the first pose before the first frame")
    reduce_keys: BoolProperty(name="Reduce Keys", default=False,
                              description="Keep only the keys needed to stay within the tolerance")
    tolerance: FloatProperty(name="Tolerance", default=0.5, min=0.0, max=20.0,
                             description="Largest deviation of the reduced keys from the simulation, degrees")
    mjcf_path: StringProperty(name="Write MJCF", default="", subtype='FILE_PATH',
                              description="Also write the MuJoCo model to this file, for inspection (empty: no file)")
    assign: BoolProperty(name="Assign Result", default=True,
                         description="Assign the baked action to the armature (the original stays as it is)")

    @classmethod
    def poll(cls, context):
        message = unavailable(context)
        if message:
            cls.poll_message_set(message)
            return False
        return True

    def execute(self, context):
        wm = context.window_manager
        wm.progress_begin(0, 100)
        try:
            report, _ = run(context, self._settings(), progress=lambda f: wm.progress_update(int(100 * f)))
        except SimulateError as error:
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}
        finally:
            wm.progress_end()
        self.report({'INFO'}, report)
        return {'FINISHED'}

    def invoke(self, context, event):
        """From the interface: step the simulation between events, with a progress bar; Esc cancels."""
        if context.window is None:
            return self.execute(context)
        try:
            self._job = Job(context, self._settings())
        except SimulateError as error:
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}
        wm = context.window_manager
        wm.progress_begin(0, 100)
        self._timer = wm.event_timer_add(0.01, window=context.window)
        wm.modal_handler_add(self)
        context.workspace.status_text_set("Simulating... Esc to cancel")
        return {'RUNNING_MODAL'}

    def _end(self, context):
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        context.workspace.status_text_set(None)

    def modal(self, context, event):
        if event.type == 'ESC':
            self._job.cancel()
            self._end(context)
            self.report({'WARNING'}, "Simulation cancelled; nothing was written")
            return {'CANCELLED'}
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        try:
            fraction = self._job.step(0.1)
        except SimulateError as error:
            self._end(context)
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}
        if fraction is not None:
            context.window_manager.progress_update(int(100 * fraction))
            return {'RUNNING_MODAL'}
        self._end(context)
        self.report({'INFO'}, self._job.finish())
        return {'FINISHED'}

    def _settings(self) -> dict:
        return {name: getattr(self, name) for name in (
            "rate", "substeps", "tension_scale", "root_mode", "frame_start", "frame_end", "bones", "character_mass",
            "gravity_compensation", "preroll", "reduce_keys", "tolerance", "assign", "mjcf_path")}


class SimulateError(Exception):
    """Why the simulate pass stopped; nothing was written."""


# (name, lowest, highest): what `run` accepts from scripts, as the operator's properties allow
_LIMITS = (("rate", 100, 10000), ("substeps", 1, 50), ("tension_scale", 0.0, 4.0), ("character_mass", 1.0, 1000.0),
           ("preroll", 0.0, 5.0), ("tolerance", 0.0, 20.0))


def _check(options: dict) -> None:
    """Every number finite and within the operator's limits, before anything is read or built."""
    for name, low, high in _LIMITS:
        value = options.get(name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or \
                not low <= value <= high:
            raise SimulateError(f"{name} must be a number from {low:g} to {high:g}, not {value!r}; nothing was "
                                "written")
    for name in ("frame_start", "frame_end"):
        if isinstance(options.get(name), bool) or not isinstance(options.get(name), int):
            raise SimulateError(f"{name} must be a whole frame number, not {options.get(name)!r}")


class Job:
    """One simulate pass: prepared (the rig read, the reference sampled), stepped, then baked."""

    def __init__(self, context, options: dict, tension: float | None = None):
        missing = mujoco_missing()
        if missing:
            raise SimulateError(missing)
        from ..sim import control, simulate

        _check(options)
        self.options, self.clock = options, time.perf_counter()
        obj, scene = context.active_object, context.scene
        if obj is not None and obj.name not in context.view_layer.objects:
            raise SimulateError(f"'{obj.name}' is not in the view layer '{context.view_layer.name}' (its collection "
                                "is excluded): include it to simulate")
        if obj is not None and not obj.visible_get(view_layer=context.view_layer):
            raise SimulateError(f"'{obj.name}' is hidden, and Blender does not evaluate a hidden rig's pose frame by "
                                "frame, so the simulation would follow a still pose: unhide it to simulate")
        context.view_layer.update()  # the object's world matrix as set, before it is read
        try:
            action, _ = fa.channelbag_of(obj)
            names, parents, rest, lengths, limits = sim_rig.rig_arrays(obj, scene)
            keys, mapping = sim_rig.key_tensions(obj, set(names))
        except fa.MappingError as error:
            raise SimulateError(str(error)) from None
        wanted = [b.strip() for b in options["bones"].split(",") if b.strip()]
        missing_bones = [b for b in wanted if b not in names]
        if missing_bones:
            raise SimulateError(f"No bone named {', '.join(repr(b) for b in missing_bones[:4])} in '{obj.name}'")
        self.rigify = sim_rigify.is_rigify(obj)
        if self.rigify:  # simulate the DEF- chain as one tree, bake onto the FK controls
            bones = wanted or sim_rigify.default_bones(obj)
            others = [b for b in bones if not b.startswith("DEF-")]
            if others:
                raise SimulateError(f"On a Rigify rig the simulated bones are DEF- bones (baked onto the FK "
                                    f"controls): {', '.join(repr(b) for b in others[:4])} is not one")
            parents = sim_rigify.logical_parents(names, parents)
            keys = sim_rigify.key_tensions(obj, mapping, bones)
        else:
            bones = wanted or sim_rig.default_bones(obj, mapping)
        posed = [] if self.rigify else sim_rig.constrained(obj, bones)
        if posed:
            raise SimulateError(f"{', '.join(repr(b) for b in posed[:4])}{' and more' if len(posed) > 4 else ''} "
                                "are posed by constraints (IK, Copy Rotation...): keys could not hold a simulated "
                                "pose; leave them out in Bones or disable those constraints")
        if not bones:
            raise SimulateError(f"'{obj.name}' has no simulatable bones: no deforming bone is keyed (name them in "
                                "Bones)")
        start, end = options["frame_start"], options["frame_end"]
        if start == 0 and end == 0:
            lo, hi = fa.scene_frames(obj, np.asarray(action.frame_range, float))
            start, end = int(np.floor(lo)), int(np.ceil(hi))
        if end <= start:
            raise SimulateError(f"The frame range {start}-{end} is empty")
        lo, hi = fa.scene_frames(obj, np.asarray(action.frame_range, float))
        if end < lo or start > hi:
            raise SimulateError(f"The frame range {start}-{end} misses the action, which plays frames {lo:g}-{hi:g}; "
                                "nothing was written")
        frames = np.arange(start, end + 1, dtype=float)
        self.fps = scene.render.fps / scene.render.fps_base
        pose, world = sim_rig.sample_pose(obj, scene, frames)
        local = sim_rig.local_rotations(parents, rest, pose)
        ref = control.Reference(self.fps, frames, local, world[:, None] @ pose, keys)
        from ..sim import model as sim_model

        rig = sim_model.Rig(names, parents, rest, lengths, limits)
        settings = control.Settings(rate=float(options["rate"]), substeps=int(options["substeps"]),
                                    tension=tension, tension_scale=float(options["tension_scale"]),
                                    gravity_compensation=bool(options["gravity_compensation"]),
                                    preroll=float(options["preroll"]), root=options["root_mode"],
                                    total_mass=float(options["character_mass"]),
                                    balance_gain=float(options.get("balance_gain", 1.0)))
        balance = None
        if settings.root == "STANDING":
            from ..sim import balance as sim_balance
            balance = sim_balance.Controller
        self.obj, self.action, self.frames = obj, action, frames
        self.arrays = dict(names=names, parents=parents, rest=rest, pose=pose, world=world,
                           scale=sim_rig.metres_per_unit(obj, scene))
        self.steps = simulate.steps(rig, ref, settings, bones, balance)
        self.result = None

    def step(self, budget: float = float("inf")) -> float | None:
        """Simulate for about `budget` seconds of wall time: the fraction done, or None when finished."""
        from ..sim import simulate

        until = time.perf_counter() + budget
        try:
            while True:
                fraction = next(self.steps)
                if time.perf_counter() >= until:
                    return fraction
        except StopIteration as done:
            self.result = done.value
            return None
        except simulate.SimulationError as error:
            raise SimulateError(str(error)) from None

    def cancel(self) -> None:
        self.steps.close()

    def finish(self) -> str:
        """Bake the finished simulation; the report."""
        result, options, frames, fps = self.result, self.options, self.frames, self.fps
        if options.get("mjcf_path"):
            path = bpy.path.abspath(options["mjcf_path"])
            try:
                with open(path, "w", encoding="utf-8") as f:
                    f.write(result.character.mjcf())
            except OSError as error:
                raise SimulateError(f"Could not write the MJCF file {path}: {error}; nothing was baked") from None
        pose = _pose_state(self.obj)
        note = sim_rig.scale_note(self.obj, bpy.context.scene)
        options = dict(options, notes=[note] if note else [])
        try:
            if self.rigify:
                kept, total, worst = bake_rigify(self.obj, self.action, result, options, self.arrays)
            else:
                kept, total, worst = bake(self.obj, self.action, result, options, self.arrays)
        finally:
            _put_pose(pose)
            self.obj.update_tag(refresh={'OBJECT', 'DATA'})
        seconds = time.perf_counter() - self.clock
        i = int(np.argmax(result.error_rms))
        text = (f"Simulated {len(result.bones)} bones over {len(frames)} frames in {seconds:.2f} s "
                f"({(frames[-1] - frames[0]) / fps / max(seconds, 1e-9):.0f}x real time); tracking RMS "
                f"{float(np.sqrt(np.mean(result.error_rms ** 2))):.1f} deg, worst {result.bones[i]} "
                f"{result.error_rms[i]:.1f} deg RMS / {result.error_max[i]:.1f} max; baked into "
                f"'{options.get('baked', self.action.name + SUFFIX)}'")
        if options["reduce_keys"]:
            text += f" ({kept} of {total} keys kept, largest deviation {worst:.2f} deg)"
        for key, value in result.extra.items():
            if isinstance(value, str):
                text += f"; {key}: {value}"
        for note in list(result.notes) + options["notes"]:
            text += f"; {note}"
        return text


def run(context, options: dict, progress=None, tension: float | None = None):
    """The operator's work, callable from scripts: simulate and bake; returns (the report, the `sim` Result).
    Raises SimulateError with nothing written. `progress(fraction)` may return False to cancel. `tension`
    overrides every element's tension (for comparisons)."""
    job = Job(context, options, tension)
    while (fraction := job.step(0.0)) is not None:
        if progress is not None and progress(fraction) is False:
            job.cancel()
            raise SimulateError("Cancelled; nothing was written")
    return job.finish(), job.result


def root_basis(arrays: dict, name: str, world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rotation quaternions (F, 4), location in armature units (F, 3)) of a bone's basis that puts it at the world
    poses `world` (F, 4, 4, metres), under its parent's pose as sampled."""
    from ..sim import quat as Q

    i = arrays["names"].index(name)
    arm = np.linalg.inv(arrays["world"]) @ world  # armature space, metres
    p = int(arrays["parents"][i])
    rest = arrays["rest"]
    if p >= 0:
        under = arrays["pose"][:, p] @ (np.linalg.inv(rest[p]) @ rest[i])
    else:
        under = np.broadcast_to(rest[i], arm.shape)
    basis = np.linalg.inv(under) @ arm
    return Q.continuous(Q.from_matrix(basis[:, :3, :3])), basis[:, :3, 3] / arrays["scale"]


def _assign(obj, target) -> None:
    ad = obj.animation_data
    handle = ad.action_slot.handle
    ad.action = target
    for candidate in target.slots:
        if candidate.handle == handle:
            ad.action_slot = candidate
            break


def bake_rigify(obj, action, result, options, arrays) -> tuple[int, int, float]:
    """Bake onto a Rigify rig's FK controls (the baked action is played while it is baked, then assigned or
    not as asked)."""
    import bpy

    target, cb = baked_action(obj, action, options.setdefault("notes", []))
    original = obj.animation_data.action
    _assign(obj, target)
    try:
        tolerance = float(options["tolerance"]) if options["reduce_keys"] else 0.0
        out = sim_rigify.bake(obj, bpy.context.scene, cb, result, arrays, tolerance)
        _record_bake(obj, target)
        options["baked"] = target.name
        return out
    finally:
        if not (options["assign"] and fa.tweaked_strip(obj) is None):
            _assign(obj, original)


def bake(obj, action, result, options, arrays=None) -> tuple[int, int, float]:
    """Write the simulated bones into `<action> [simulated]`: (keys kept, keys sampled, largest deviation).
    A standing root's rotation and location are written too."""
    from ..sim import keys as sim_keys

    target, cb = baked_action(obj, action, options.setdefault("notes", []))
    pbs = obj.pose.bones
    kept_total, total, worst = 0, 0, 0.0
    rows = [(name, result.local[:, b], None) for b, name in enumerate(result.bones)]
    for name, world in result.root_world.items():
        rows.append((name, *root_basis(arrays, name, world)))
    for name, rotation, location in rows:
        pb = pbs[name]
        if location is not None:
            frames_ = fa.action_frames(obj, result.frames)
            fa.write_samples(cb, fa.bone_path(name, "location"), [frames_] * 3, list(location.T), group_name=name)
        prop, values, to_q = channel_values(pb.rotation_mode, rotation)
        if options["reduce_keys"]:
            idx, dev = sim_keys.reduce(result.frames, values, float(options["tolerance"]), to_q)
        else:
            idx, dev = np.arange(len(result.frames)), 0.0
        worst = max(worst, dev)
        kept_total += len(idx) * values.shape[1]
        total += len(result.frames) * values.shape[1]
        path = fa.bone_path(name, prop)
        frames_ = fa.action_frames(obj, result.frames[idx])
        fa.write_samples(cb, path, [frames_] * values.shape[1], [values[idx, c] for c in range(values.shape[1])],
                         group_name=name)
    _record_bake(obj, target)
    options["baked"] = target.name
    if options["assign"] and fa.tweaked_strip(obj) is None:
        _assign(obj, target)
    elif options["assign"]:
        options["notes"].append("not assigned: the armature is in NLA tweak mode (assign the baked action to a strip "
                                "to play it)")
    return kept_total, total, worst


def _pose_state(obj) -> list:
    """Every pose bone's transform channels and number custom properties (a Rigify switch such as IK_FK)."""
    out = []
    for pb in obj.pose.bones:
        props = {k: pb[k] for k in pb.keys() if isinstance(pb[k], (int, float)) and not isinstance(pb[k], bool)}
        out.append((pb, tuple(pb.location), tuple(pb.rotation_quaternion), tuple(pb.rotation_euler),
                    tuple(pb.rotation_axis_angle), tuple(pb.scale), props))
    return out


def _put_pose(state) -> None:
    """The pose as it was before the bake: a channel the original action does not key (a standing root's location,
    a Rigify switch) must not keep the value the bake left in it."""
    for pb, loc, quat, euler, axis_angle, scale, props in state:
        pb.location, pb.rotation_quaternion, pb.rotation_euler = loc, quat, euler
        pb.rotation_axis_angle, pb.scale = axis_angle, scale
        for key, value in props.items():
            if pb.get(key) != value:
                pb[key] = value


classes = (AESTHETIC_OT_simulate,)
