# SPDX-License-Identifier: GPL-3.0-or-later
"""A live-edit session: one edit whose properties change many times in a row (a slider, a script exploring values).

    from bl_ext.user_default.aesthetic_edits.operators.live import LiveEdit

    session = LiveEdit(rig, "amplitude", factor=1.2, only_selected=False)  # reads the action once, edits, writes
    session.update(factor=1.5)    # recomputed from the keys as they were when the session began
    session.update(factor=1.2)    # the same keys as after the first call, to the bit
    session.confirm()             # keep the result: one undo step, the original kept as the operators keep it
    # or session.cancel()         # put back every key exactly as it was before the session began

`edit` is "succession", "amplitude", "extent" or "tension"; the keywords are that operator's property names with
its defaults (`aesthetic.amplitude`'s `factor`, `reference`, `only_selected`, ...: read from the operator's RNA, so
the session and the operator share one vocabulary, limits and enum items included). Bad values raise ValueError
with the reason and leave the keys as the last good update left them.

The session reads the action and finds its pose structure once; each update puts the tracks back as read (the
tracks' originals, in memory), edits them, and writes only the curves that differ from what Blender holds now:
curves the edit changes, and curves an earlier update changed that this one leaves alone (they get back their
original bits). The first write keeps the action's original (`operators/originals.py`), as an operator does.

`only_selected` and `skip_unusable` change what is read: updating them puts the keys back and reads again.
Selected bones are taken when the session begins (and again when `only_selected` is updated).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import numbers

import bpy
import numpy as np

from ..aesthetic_edits import memo
from . import compat, edit_ops
from . import fcurve_adapter as fa
from . import ik_arms, originals, profile
from .run import _end_notes, nla_message, prepare

EDITS = {
    "succession": edit_ops.AESTHETIC_OT_succession,
    "amplitude": edit_ops.AESTHETIC_OT_amplitude,
    "extent": edit_ops.AESTHETIC_OT_extent,
    "tension": edit_ops.AESTHETIC_OT_tension,
}
_READS = ("only_selected", "skip_unusable")  # properties that change what is read
# The action's ID properties a session may change, put back as they were on cancel.
_ACTION_PROPS = (originals.ORIGINALS_PROP, originals.LEGACY_PROP, fa.TENSION_PROP, fa.STRUCTURE_PROP)


def properties_of(edit: str) -> dict:
    """The operator's properties (RNA definitions) by name: the vocabulary of `LiveEdit(obj, edit, ...)`."""
    if edit not in EDITS:
        raise ValueError(f"unknown edit '{edit}': choose one of {', '.join(EDITS)}")
    cls = EDITS[edit]
    if not cls.is_registered:
        raise RuntimeError(f"{cls.bl_idname} is not registered: enable the Aesthetic Edits extension first")
    group, name = cls.bl_idname.split(".")
    rna = getattr(getattr(bpy.ops, group), name).get_rna_type()  # the operator's own properties
    return {p.identifier: p for p in rna.properties if p.identifier != "rna_type"}


def defaults_of(edit: str) -> dict:
    """The operator's property defaults, by name."""
    return {name: _default(p) for name, p in properties_of(edit).items()}


def _default(prop):
    if prop.type == 'ENUM':
        return prop.default_flag if prop.is_enum_flag else prop.default
    return prop.default


def _checked(edit: str, prop, value):
    """The value, if the operator's property accepts it; otherwise a ValueError saying why."""
    where = f"aesthetic.{edit}: '{prop.identifier}'"
    if prop.type == 'BOOLEAN':
        if not isinstance(value, (bool, np.bool_)):
            raise ValueError(f"{where} must be True or False, not {value!r}")
        return bool(value)
    if prop.type in ('FLOAT', 'INT'):
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
            raise ValueError(f"{where} must be a number, not {value!r}")
        try:
            value = float(value) if prop.type == 'FLOAT' else value
        except OverflowError:
            raise ValueError(f"{where} must be between {prop.hard_min:g} and {prop.hard_max:g}, not {value!r}") \
                from None
        if prop.type == 'INT' and value != int(value):
            raise ValueError(f"{where} must be a whole number, not {value!r}")
        if not math.isfinite(value):
            raise ValueError(f"{where} must be a finite number, not {value!r}")
        if not prop.hard_min <= value <= prop.hard_max:
            raise ValueError(f"{where} must be between {prop.hard_min:g} and {prop.hard_max:g}, not {value:g}")
        # stored as the operator stores it (a float property holds a float32), so the edit is the operator's
        return float(np.float32(value)) if prop.type == 'FLOAT' else int(value)
    if prop.type == 'ENUM':
        items = [item.identifier for item in prop.enum_items]
        if not isinstance(value, str) or value not in items:
            raise ValueError(f"{where} must be one of {', '.join(items)}, not {value!r}")
        return value
    if prop.type == 'STRING':
        if not isinstance(value, str):
            raise ValueError(f"{where} must be text, not {value!r}")
        return value
    raise ValueError(f"{where} cannot be set from a live edit")


class _Settings:
    """The operator's properties as attributes, so the operator's own `make_edit` builds the engine edit."""

    intensity = edit_ops._AestheticEdit.intensity

    def __init__(self, values: dict) -> None:
        self.__dict__.update(values)


def _clone(track):
    """A copy of a track whose arrays can be edited freely; the originals it compares against are shared, and so
    are its key arrays while they are still those (read-only: an edit copies one before changing it)."""
    out = copy.copy(track)
    for name, value in vars(track).items():
        if isinstance(value, np.ndarray) and value.flags.writeable:
            setattr(out, name, value.copy())
    return out


class LiveEdit:
    """One edit of one armature's action, recomputed from the same original keys as its properties change.

    `LiveEdit(obj, edit, **properties)` reads the assigned action, applies the edit with the operator's defaults
    overridden by `properties` and writes it (so the viewport shows it); `update(**properties)` changes any of them
    and recomputes; `confirm()` keeps the result as one undo step; `cancel()` puts the keys back exactly as they were
    before the session began. After either the session is over. Raises ValueError (bad values, with the keys as the
    last good update left them) and fa.MappingError (an action that cannot be edited: nothing was changed).
    """

    def __init__(self, obj, edit: str, **properties) -> None:
        self.edit = edit
        self._vocabulary = properties_of(edit)
        self._operator = EDITS[edit]
        self.obj = obj
        message = nla_message(obj)
        if message:
            raise fa.MappingError(message)
        action, _ = fa.channelbag_of(obj)
        # The session's own action and slot: confirm and cancel work on them even if the rig's assignment changes.
        self._action, self._slot = action, obj.animation_data.action_slot
        self._action_props = {name: _plain(action.get(name)) for name in _ACTION_PROPS if name in action}
        self._created: list[str] = []  # actions the session made (the kept original, a hand-edits copy)
        self._keep_notes: list[str] = []  # what keeping the original said (hand edits kept before the session)
        self._chosen = None  # the selected bones, taken at the start and when only_selected is switched on
        self._scopes: dict = {}  # (time scope, bones) -> its frames, taken when first used (see edit_ops.time_scope)
        self._co: dict = {}  # (data path, index) -> the curve's key co as this session last left it (float32 bytes)
        self._rest: dict = {}  # (data path, index) -> the rest a hand edit can change, as left (`_rest`)
        self._whole: set = set()  # data paths the current write rewrites whole (keys added or removed)
        self._mapping = None
        self._read_key = None
        self._pristine: list = []  # the tracks as read, before any structure was laid over them
        self._structures: dict = {}  # options that find the pose structure -> the structure found
        self._arms: dict = {}  # arm chains -> the IK arms found (extent only)
        self._memo: dict = {}  # the engine's derived results (aesthetic_edits.memo), kept between updates
        self._saved: dict = {}  # (data path, index) -> the curve's keys before this session first wrote it
        self._dirty: dict = {}  # data path -> (key arrays written, whether the key count changed)
        self._kept = False
        self.finished = False
        self.result = None  # the last update's PendingEdit (its notes, changed tracks, tension set)
        self.notes: list[str] = []  # after confirm: what the user should know (as an operator reports it)
        self.properties = defaults_of(edit)
        from . import stack  # (stack imports this module)

        self._recorder = stack.Recorder(obj)  # before the first write: the edit stack's base
        try:
            self.update(**properties)
        except BaseException:
            self._recorder.discard()
            raise

    # -- the session ---------------------------------------------------------------------------------------------
    def update(self, **properties) -> None:
        """Change any of the edit's properties and recompute it from the original keys; writes the curves that
        change. Raises ValueError for a bad value (then the keys stay as they were)."""
        self._alive()
        self._check_rig(changing=True)
        values = dict(self.properties)
        for name, value in properties.items():
            prop = self._vocabulary.get(name)
            if prop is None:
                raise ValueError(f"aesthetic.{self.edit} has no property '{name}' (it has "
                                 f"{', '.join(sorted(self._vocabulary))})")
            values[name] = _checked(self.edit, prop, value)
        settings = _Settings(profile.overrides(self.obj, values))  # the rig's own root and arm chains, if set
        try:
            edit = self._operator.make_edit(settings)
        except TypeError as error:
            raise ValueError(f"aesthetic.{self.edit}: {error}") from None
        bones = self._bones(values)
        options = edit_ops.edit_options(settings, bones, scope=self._scope(values, bones))
        if self._mapping is not None:
            self._refuse_hand_edits()
        self._ensure_read(values, bones)
        rep = self._mapping.representation
        rep.tracks = [_clone(t) for t in self._pristine]
        edit = self._with_arms(edit, values)
        key = (options.key_poses, options.tolerance_deg, options.pose_window, options.loop)
        try:
            with memo.session(self._memo):  # what the edit derives from the original keys, kept between updates
                pending = prepare(self.obj, [edit], options, mapping=self._mapping,
                                  structure=self._structures.get(key), record=key not in self._structures)
        except KeyError as error:  # a name the edit looks up (a root bone, a pose) that is not there
            raise ValueError(f"aesthetic.{self.edit}: {error.args[0] if error.args else error}") from None
        if pending.built_structure is not None:
            self._structures[key] = pending.built_structure
        self._write(rep.tracks, pending.changed)
        self.properties = values
        self.result = pending

    def confirm(self, undo_push: bool = True) -> None:
        """Keep the result, with the original kept as the operators keep it, as one undo step (`undo_push=False`
        from an operator that makes its own step, such as a modal slider with the UNDO option). A result that
        changes nothing (the last update was neutral) leaves the action as it was, with no original kept."""
        self._alive()
        self._check_rig(changing=False)
        mapping, pending = self._mapping, self.result
        self.notes = list(pending.notes) + self._keep_notes
        hand = self._hand_changed()
        changed = bool(self._dirty or pending.tension_set)
        if changed:
            fa.write_structure(mapping.action, _recorded(pending), mapping.slot)
            originals.record(mapping)
            end = max((float(t.times[-1]) for t in mapping.representation.tracks), default=pending.old_end)
            if end > pending.old_end + 1e-6:
                self.notes += _end_notes(self.obj, pending.old_end, end)
        else:
            self._put_back()
            self._forget()
        # the edit stack's entry (the modal slider, scripts): the same record as the operator's
        from . import stack  # (stack imports this module)
        self.notes += self._recorder.commit(self.edit, self.properties, self._chosen if self.properties[
            "only_selected"] else None, changed, mapping,
            scope=stack.recorded_scope(pending.options, self.properties["time_scope"]), last=True)
        if hand:
            self.notes.append(self._keep_hand_edits(changed))
        self.obj.update_tag(refresh={'OBJECT'})
        self._finish()
        if undo_push:
            bpy.ops.ed.undo_push(message=f"Aesthetic {self._operator.bl_label}")

    def _keep_hand_edits(self, changed: bool) -> str:
        """Keys changed by hand during the session stay as they are, and count as hand edits from now on: the
        records just made read them as the edit's own, so they are marked, and the stack asks (keep them as the
        new original, or apply the stack) before it runs again, and a restore keeps a copy of them first."""
        from . import stack

        action, slot = self._action, self._slot
        if not changed:
            return "keys changed by hand during the live edit are kept as they are now"
        originals.mark_hand_edited(action, slot)
        own = stack.stack_of(action, slot)
        if own is not None:
            own.fingerprint = stack.HAND_EDITED
        return ("keys changed by hand during the live edit are kept as they are now, as hand edits: the edit stack "
                "asks what to do with them before it runs again, and Restore Original keeps a copy of them")

    def cancel(self) -> None:
        """Put back every key (and the tension, the recorded structure, the kept original) exactly as before."""
        self._alive()
        self._check_rig(changing=False)
        changed = [k for k in self._hand_changed() if k[0] in self._dirty]  # what putting back would undo
        if changed:  # never discarded without a word: kept as a copy before the keys go back
            kept = originals.keep_copy(self._action, self._slot, "hand edits")
            self.notes = [f"keys of {_names(changed)} were changed by hand during the live edit: they are kept as "
                          f"they were in '{kept.name}'"]
        self._put_back()
        self._forget()
        self._recorder.discard()
        self.obj.update_tag(refresh={'OBJECT'})
        self._finish()

    # -- inside ----------------------------------------------------------------------------------------------------
    def _alive(self) -> None:
        if self.finished:
            raise RuntimeError("this live edit is over (confirmed or cancelled): start a new LiveEdit")

    def _finish(self) -> None:
        self.finished = True
        self._memo.clear()  # what the engine kept for the updates (it can be large)

    def _check_rig(self, changing: bool) -> None:
        """The rig, its action and the curves read are still there, and (for an update) the action is still the
        one assigned; otherwise a RuntimeError, with nothing changed. After an undo or a file reload the data this
        session holds is gone: the session ends rather than touch it."""
        try:
            self.obj.name, self._action.name
        except ReferenceError:
            self.finished = True
            self._memo.clear()
            raise RuntimeError("the armature or its action was removed or replaced while the live edit was open "
                               "(undo, file reload): the live edit is over and changes nothing more") from None
        mapping = self._mapping
        if mapping is not None:
            present = {(fc.data_path, fc.array_index) for fc in mapping.channelbag.fcurves}
            gone = sorted(k for k in mapping.curves if k not in present)
            if gone:
                for k in gone:  # deleted by the user: never touched again
                    del mapping.curves[k]
                    self._co.pop(k, None)
                    self._rest.pop(k, None)
                    self._saved.pop(k, None)
                if changing:
                    raise RuntimeError(f"F-curves were deleted during the live edit ({gone[0][0]}[{gone[0][1]}]"
                                       f"{' and more' if len(gone) > 1 else ''}): confirm or cancel it")
        ad = self.obj.animation_data
        if changing and (ad is None or ad.action != self._action or ad.action_slot != self._slot):
            raise RuntimeError(f"'{self.obj.name}' no longer has action '{self._action.name}' (its slot "
                               f"'{self._slot.name_display}') assigned as it had when the live edit began: confirm "
                               "or cancel the live edit")

    def _note_keys(self, keys=None) -> None:
        """Remember how the session leaves these curves (all the mapping's curves if None)."""
        curves = self._mapping.curves
        for k in (curves if keys is None else keys):
            if k in curves:
                self._co[k] = _co(curves[k]).tobytes()
                self._rest[k] = _rest(curves[k])

    def _note_written(self, track, fields: set[str], resized: bool) -> None:
        """Remember the co just written from a track: what the track holds, as Blender stores it (update() keeps
        keys in place when their times increase; otherwise they are read back). The rest of `_rest` is read back
        only where the write can have changed it (types, interpolation or easing written, keys added or removed,
        handles update() does not recompute)."""
        keys = [(track.dof.data_path, index) for index in track.dof.components]
        if len(track.times) > 1 and not np.all(np.diff(track.times.astype(np.float32)) > 0):
            self._note_keys(keys)
            return
        co = np.empty((len(track.times), 2), dtype=np.float32)
        co[:, 0] = track.times
        again = resized or bool(fields & _REST_FIELDS)
        for c, key in enumerate(keys):
            co[:, 1] = track.values[:, c]
            self._co[key] = co.tobytes()
            if again or key not in self._rest or self._rest[key][2] is not None:
                self._rest[key] = _rest(self._mapping.curves[key])

    def _hand_changed(self, rest_of=None, co: bool = True, full: bool = True) -> list:
        """The curves whose keys differ from how this session last left them: moved or re-valued, or (on the curves
        of the data paths `rest_of`, all if None) a handle type, interpolation or easing changed, or a handle moved
        that update() does not recompute (a moved auto handle becomes aligned: its type tells). `co=False`: the
        rest only; `full=False`: of the rest, only the handle types (and handles) except on curves rewritten whole
        (`_whole`: keys added or removed)."""
        if self._mapping is None or not self._co:
            return []
        # Bit for bit, as Blender stores them (a bytes compare: a hand edit to -0.0 counts, as any other would)
        return [k for k, fc in self._mapping.curves.items() if k in self._co and (
            (co and _co(fc).tobytes() != self._co[k])
            or ((rest_of is None or k[0] in rest_of) and self._rest_changed(k, fc, full or k[0] in self._whole)))]

    def _rest_changed(self, key, fc, full: bool = True) -> bool:
        """`full=False`: only the handle types (and handles), what a write that keeps the keys' count depends on (it
        leaves interpolation, easing and the key types as they are)."""
        was = self._rest.get(key)
        if was is None:
            return True
        if full:
            return _rest(fc) != was
        kp = fc.keyframe_points
        n = len(kp)
        if _types(kp, n) != was[0]:
            return True
        return was[2] is not None and _handles(kp, n) != was[2]

    def _refuse_hand_edits(self, rest_of=(), co: bool = True, full: bool = True) -> None:
        """Refuse (RuntimeError) keys moved by hand anywhere, and other hand edits on the curves of `rest_of` (those
        the next write rewrites: elsewhere they stay as the user left them, whatever this session does)."""
        changed = self._hand_changed(rest_of, co, full)
        if changed:
            raise RuntimeError(f"keys of {_names(changed)} were changed outside the live edit since its last update: "
                               "confirm it (the keys stay as they are now) or cancel it (the keys go back to how "
                               "they were before it, the changed ones kept as an '[hand edits]' copy)")

    def _bones(self, values: dict):
        if not values["only_selected"]:
            self._chosen = None
            return None
        if self._chosen is None:  # the selection when the session began, or when only_selected was switched on
            chosen = frozenset(pb.name for pb in self.obj.pose.bones if compat.pose_bone_selected(pb))
            if not chosen:
                raise ValueError("No pose bones selected: select bones or use only_selected=False")
            self._chosen = chosen
        return self._chosen

    def _scope(self, values: dict, bones) -> dict:
        """The time scope's frames, read once per scope and bone set: the preview range and the selected keys as they
        were when the session first used them (its own writes never change what it edits)."""
        key = (values["time_scope"], bones)
        if key not in self._scopes:
            try:
                self._scopes[key] = edit_ops.time_scope(self.obj, values["time_scope"], bones)
            except fa.MappingError as error:
                raise ValueError(str(error)) from None
        return self._scopes[key]

    def _ensure_read(self, values: dict, bones) -> None:
        read_key = (bones, values["skip_unusable"])
        if self._mapping is not None and read_key == self._read_key:
            return
        if self._mapping is not None:  # read again from the keys as they were
            self._put_back()
        try:
            mapping = fa.read(self.obj, skip_unusable=values["skip_unusable"], bones=bones)
        except fa.MappingError as error:
            if self._mapping is not None:  # back to the last good update's keys
                self._chosen = self._read_key[0]
                self.update(**self.properties)
            raise ValueError(str(error)) from None
        self._mapping = mapping
        self._co.clear()
        self._rest.clear()
        self._note_keys()
        self._read_key = read_key
        self._pristine = [_clone(t) for t in self._mapping.representation.tracks]
        self._structures.clear()
        self._arms.clear()
        self._memo.clear()

    def _with_arms(self, edit, values: dict):
        """Extent on IK arms measures Blender's evaluated pose: find the arms once, and evaluate the original keys
        (curves an update wrote are put back before Blender evaluates frames it has not evaluated yet)."""
        if self.edit != "extent" or edit["ik_arms"] is not None:
            return edit
        key = values["arm_chains"]
        if key not in self._arms:
            found = ik_arms.with_ik_arms(edit, self.obj, self._mapping.representation)["ik_arms"] or []
            self._arms[key] = [dataclasses.replace(arm, evaluate=self._original_pose(arm.evaluate)) for arm in found]
        out = copy.copy(edit)
        out.values = dict(edit.values, ik_arms=self._arms[key])
        return out

    def _original_pose(self, evaluate):
        def original(bones, frames):
            if self._dirty and any(float(f) not in evaluate.cache for f in np.unique(frames)):
                self._put_back()
            return evaluate(bones, frames)
        return original

    def _write(self, tracks, changed) -> None:
        mapping = self._mapping
        # (the handle types the write found stay right: one changed by hand since is refused, `_hand_changed`)
        now = {track.dof.data_path: (track, track.changed_fields()) for track in changed}
        # Before anything is written: hand edits the write would overwrite, or that change what it writes (handle
        # types); interpolation and easing only where whole curves are rewritten (keys added or removed).
        self._whole = {p for p, (t, _) in now.items() if len(t.times) != len(t._original[0]) or t.resampled} | {
            p for p, (_, resized) in self._dirty.items() if resized}
        self._refuse_hand_edits(set(now) | set(self._dirty), co=False, full=False)
        if not self._kept and (now or self._dirty or mapping._tension_read != fa._tension_of_tracks(tracks)):
            self._keep_original()
        by_path = {t.dof.data_path: t for t in tracks}
        for path in [p for p in self._dirty if p not in now]:  # changed before, not now: back to the original
            self._restore_track(by_path[path])
        for path, (track, fields) in now.items():
            resized = len(track.times) != len(track._original[0]) or track.resampled
            wrote, was_resized = self._dirty.get(path, (set(), False))
            if resized or was_resized:  # start from the original keys, as a one-shot edit does
                self._restore_track(track, note=False)
                wrote = set()
            self._save(track)
            fa.write_track(mapping, track, fields | wrote)
            self._dirty[path] = (fields | wrote, resized)
            self._note_written(track, fields | wrote, resized or was_resized)
        fa.write_tension(mapping)
        self.obj.update_tag(refresh={'OBJECT'})

    def _keep_original(self) -> None:
        if not self._kept:
            known = set(bpy.data.actions)
            # while the keys are still the action's own (before the first write)
            originals.keep(self._mapping, self._keep_notes)
            self._created += [a.name for a in bpy.data.actions if a not in known]
            self._kept = True

    def _save(self, track) -> None:
        for index in track.dof.components:
            key = (track.dof.data_path, index)
            if key not in self._saved:
                self._saved[key] = fa.curve_keys(self._mapping.curves[key])

    def _restore_track(self, track, note: bool = True) -> None:
        """The track's curves back as they were before the session wrote them (`note=False`: for a write that
        follows at once, which notes them)."""
        for index in track.dof.components:
            key = (track.dof.data_path, index)
            if key in self._saved:
                fa.set_curve_keys(self._mapping.curves[key], self._saved[key])
                if note:
                    self._note_keys([key])
        self._dirty.pop(track.dof.data_path, None)

    def _put_back(self) -> None:
        """Every curve this session wrote, and the stored tension, back to what they were before the session."""
        for key, state in self._saved.items():
            if key[0] in self._dirty:
                fa.set_curve_keys(self._mapping.curves[key], state)
                self._note_keys([key])
        self._dirty.clear()
        if self._mapping is not None:
            self._restore_prop(self._mapping.action, fa.TENSION_PROP)
            self._mapping._tension_read = fa._tension_of_tracks(self._pristine)

    def _restore_prop(self, action, name: str) -> None:
        before = self._action_props.get(name)
        if before is None:
            if name in action:
                del action[name]
        elif _plain(action.get(name)) != before:
            action[name] = before

    def _forget(self) -> None:
        """The action's properties as before the session, and no original kept by it."""
        for name in _ACTION_PROPS:
            self._restore_prop(self._action, name)
        for name in self._created:  # the original kept and any hand-edits copy: the keys are as before again
            made = bpy.data.actions.get(name)
            if made is not None:
                bpy.data.actions.remove(made)
        self._created.clear()
        self._keep_notes.clear()
        self._kept = False


def _co(fc) -> np.ndarray:
    kp = fc.keyframe_points
    buf = np.empty(2 * len(kp), dtype=np.float32)
    kp.foreach_get("co", buf)
    return buf


_REST_FIELDS = {"handle_left_type", "handle_right_type", "interpolation", "easing"}
_FREE_OR_ALIGNED = np.zeros(8, dtype=bool)
_FREE_OR_ALIGNED[[0, 3]] = True  # handle types update() leaves where they are (by their foreach values)
_OTHER_INTS = ("interpolation", "easing", "type")  # (the key type: keyframe, breakdown, ...)
_OTHER_FLOATS = ("back", "amplitude", "period")  # the easing parameters


def _types(kp, n: int) -> bytes:
    types = np.empty(2 * n, dtype=np.int32)
    kp.foreach_get("handle_left_type", types[:n])
    kp.foreach_get("handle_right_type", types[n:])
    return types.tobytes()


def _handles(kp, n: int) -> bytes:
    handles = np.empty(4 * n, dtype=np.float32)
    kp.foreach_get("handle_left", handles[:2 * n])
    kp.foreach_get("handle_right", handles[2 * n:])
    return handles.tobytes()


def _rest(fc) -> tuple[bytes, bytes, bytes | None]:
    """What a hand edit can change on a curve besides the keys' co, as bytes: the handle types; the interpolation,
    easing, key type and easing parameters; and the handles themselves where some are free or aligned (None
    otherwise: update() recomputes the others from the co, and dragging one makes it aligned)."""
    kp = fc.keyframe_points
    n = len(kp)
    types = _types(kp, n)
    ints = np.empty((len(_OTHER_INTS), n), dtype=np.int32)
    floats = np.empty((len(_OTHER_FLOATS), n), dtype=np.float32)
    for row, name in enumerate(_OTHER_INTS):
        kp.foreach_get(name, ints[row])
    for row, name in enumerate(_OTHER_FLOATS):
        kp.foreach_get(name, floats[row])
    free = _FREE_OR_ALIGNED[np.clip(np.frombuffer(types, dtype=np.int32), 0, len(_FREE_OR_ALIGNED) - 1)].any()
    return types, ints.tobytes() + floats.tobytes(), _handles(kp, n) if free else None


def _names(keys) -> str:
    paths = sorted({path for path, _ in keys})
    return ", ".join(paths[:3]) + (f" and {len(paths) - 3} more" if len(paths) > 3 else "")


def _recorded(pending) -> dict:
    from ..aesthetic_edits.representation import recorded_structure

    options = pending.options
    return recorded_structure(pending.action, options.key_poses, pending.tolerance, options.pose_window,
                              pending.mapping.markers)


def _plain(value):
    """An ID property as plain Python data (groups as dicts), to compare and to put back."""
    return value.to_dict() if hasattr(value, "to_dict") else (value.to_list() if hasattr(value, "to_list")
                                                               else value)
