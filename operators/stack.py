# SPDX-License-Identifier: GPL-3.0-or-later
"""The non-destructive edit stack: every aesthetic edit of an action slot, recorded, so it can be changed later.

What is stored (registered properties, so they survive save and reload, undo and redo):
- `Action.aesthetic_stack.stacks`: one `AESTHETIC_PG_stack` per edited slot (`slot_handle`), holding its `entries`
  (edit, target label, bones, enabled, and the edit's parameters as the operator's own property names, one pointer
  group per edit kind), `base` (the keys the entries run on, a fake-user action), `original` (the slot's kept original,
  `operators/originals.py`, for Revert), `fingerprint` (the keys the stack last produced: hand edits are told by it)
  and `user_ordered` (the user moved an entry: new ones go to the end).
- Names and datablock pointers only, never Python references (undo and reload replace every Python object).

The action is always the base run through the enabled entries top to bottom, each on the result of the ones above,
through the operators' own path (`run.prepare`, then a write that keeps no new original). For a fresh stack `base`
*is* the original. It is another action when the keys at the stack's start were not the original's (a file from the
release before the stack, or an applied stack, or hand edits baked): then those keys are the base ("baked edits
before the stack"), and Revert still goes back to the original. Nothing else writes these properties.
"""

from __future__ import annotations

import functools
import json
import re
import time

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, IntProperty, PointerProperty,
                       StringProperty)

from ..aesthetic_edits import memo, script
from . import compat, edit_ops
from . import fcurve_adapter as fa
from . import originals, profile
from .live import EDITS, _Settings
from .run import prepare

STAGES = ("tension", "amplitude", "extent", "succession")  # the documented stage order (see README)
BASE_OF = "aesthetic_stack_base_of"  # on a stack's base action: the action whose stack it is (copies detect it)
_NOT_PARAMETERS = ("only_selected",)  # an entry records its bones instead
_quiet = [0]  # > 0 while the stack sets its own properties: no recompute from the update callbacks


# The fingerprint of a stack whose keys hold hand edits it could not record otherwise (kept by a live edit's
# confirm): never a digest, so the keys always differ from it.
HAND_EDITED = "hand edits kept by a live edit"


class HandEdited(fa.MappingError):
    """The keys differ from what the stack produced: they were edited by hand."""


# -- the registered properties -------------------------------------------------------------------------------------
def _on_change(self, context) -> None:
    """A parameter or `enabled` changed in the panel (or from a script): recompute the stack from its base."""
    if _quiet[0]:
        return
    action = self.id_data
    found = re.search(r"stacks\[(\d+)\]", self.path_from_id())
    if not isinstance(action, bpy.types.Action) or found is None:
        return
    stack = action.aesthetic_stack.stacks[int(found.group(1))]
    obj = rig_playing(context, action, stack.slot_handle)
    if obj is None:  # (keeping the change would leave entries the keys do not show, for Apply or a preset to take)
        undone = _roll_back(action, stack)
        stack.message = ("No rig plays this action slot, so the stack cannot run: the change was undone (assign the "
                         "action, or enter tweak mode on its strip, and change it again)" if undone else
                         "No rig plays this action slot: the keys are recomputed when one does and you edit again")
        return
    try:
        recompute(obj)
    except (fa.MappingError, ValueError, KeyError) as error:
        undone = _roll_back(action, stack)
        stack.message = edit_ops.message_of(error) + (" (the change was undone)" if undone else "")


_last_good: dict = {}  # (action, slot handle) -> the entries' edit, enabled and values when the stack last ran


def _remember(action, stack) -> None:
    """The entries as the keys now show them: what a refused change goes back to."""
    _last_good[(action.session_uid, stack.slot_handle)] = [(e.edit, e.enabled, values_of(e)) for e in stack.entries]
    with quiet():
        for entry in stack.entries:  # the list's labels and the reports name the values the keys show
            name = describe(entry)
            if entry.name != name:
                entry.name = name


def _roll_back(action, stack) -> bool:
    """Put the entries' values back as they were when the stack last ran; False if that cannot be told."""
    kept = _last_good.get((action.session_uid, stack.slot_handle))
    if kept is None or len(kept) != len(stack.entries) or any(e.edit != k[0] for e, k in zip(stack.entries, kept)):
        return False
    with quiet():
        for entry, (edit, enabled, values) in zip(stack.entries, kept):
            if entry.enabled != enabled:
                entry.enabled = enabled
            group = getattr(entry, edit)
            for name, value in values.items():
                if name != "only_selected" and getattr(group, name) != value:
                    setattr(group, name, value)
    return True


@functools.cache
def _annotations(cls) -> dict:
    """The operator's property definitions that are an entry's parameters, by name."""
    return {name: p for name, p in edit_ops.property_definitions(cls).items() if name not in _NOT_PARAMETERS}


def _parameter_group(edit: str):
    """A PropertyGroup whose properties are the edit operator's own (names, limits, items), each recomputing the
    stack when it changes, so the panel draws real sliders with the operator's vocabulary."""
    props = {}
    for name, deferred in _annotations(EDITS[edit]).items():
        keywords = dict(deferred.keywords)
        keywords["update"] = _on_change
        props[name] = deferred.function(**keywords)
    return type(f"AESTHETIC_PG_stack_{edit}", (bpy.types.PropertyGroup,), {"__annotations__": props})


PARAMETER_GROUPS = {edit: _parameter_group(edit) for edit in EDITS}


def edit_of(operator) -> str:
    """The edit name ("amplitude", ...) of an edit operator instance."""
    name = getattr(type(operator), "edit", None)  # a live slider's operator names its edit
    if name in EDITS:
        return name
    return next(name for name, cls in EDITS.items() if isinstance(operator, cls))


def parameter_names(edit: str) -> list[str]:
    return list(_annotations(EDITS[edit]))


def parameter_definitions(edit: str) -> dict:
    """The edit's parameters' bpy.props definitions by name (what a script or preset may set)."""
    return dict(_annotations(EDITS[edit]))


class AESTHETIC_PG_stack_entry(bpy.types.PropertyGroup):
    __annotations__ = {
        "edit": EnumProperty(name="Edit", items=[(e, e.title(), "") for e in EDITS]),
        "enabled": BoolProperty(name="Enabled", default=True, update=_on_change,
                                description="Run this edit (off: the stack runs as if it were not there)"),
        "all_bones": BoolProperty(name="Every Bone", default=True),
        "bones": StringProperty(name="Bones", default="[]", description="The bones it edits (JSON list)"),
        "scope": StringProperty(name="Time Scope", default="",
                                description="The frames its time scope reached when it ran (JSON), kept so it "
                                            "recomputes on the same transitions"),
        **{edit: PointerProperty(type=group) for edit, group in PARAMETER_GROUPS.items()},
    }


class AESTHETIC_PG_stack(bpy.types.PropertyGroup):
    slot_handle: IntProperty(name="Slot")
    entries: CollectionProperty(type=AESTHETIC_PG_stack_entry)
    active: IntProperty(name="Active Entry", default=0)
    base: PointerProperty(type=bpy.types.Action, name="Base",
                          description="The keys the entries run on (the original, or keys baked before the stack)")
    original: PointerProperty(type=bpy.types.Action, name="Original",
                              description="The slot's kept original, for Revert")
    fingerprint: StringProperty(name="Fingerprint", description="Digest of the keys the stack last produced")
    user_ordered: BoolProperty(name="User Ordered", default=False)
    message: StringProperty(name="Message", description="Why the last change could not be recomputed")
    labelled: StringProperty(name="Labelled", description="The action's name the entries' targets start with")


class AESTHETIC_PG_stacks(bpy.types.PropertyGroup):
    stacks: CollectionProperty(type=AESTHETIC_PG_stack)
    outcome: StringProperty(name="Outcome", description="What the last stack action did (shown in the panel)")


classes = (*PARAMETER_GROUPS.values(), AESTHETIC_PG_stack_entry, AESTHETIC_PG_stack, AESTHETIC_PG_stacks)


@bpy.app.handlers.persistent
def _let_go(*_args) -> None:
    """Another file: what the re-edit session kept (the memo, the keys above the active entry) goes."""
    forget_reedit()
    _seen.clear()


@bpy.app.handlers.persistent
def _actions_changed(_scene, depsgraph) -> None:
    if depsgraph.id_type_updated('ACTION'):  # keys moved (by hand or by an edit): the panel looks again
        _seen.clear()


def register_properties() -> None:
    bpy.types.Action.aesthetic_stack = PointerProperty(type=AESTHETIC_PG_stacks)
    bpy.app.handlers.load_pre.append(_let_go)
    bpy.app.handlers.depsgraph_update_post.append(_actions_changed)


def unregister_properties() -> None:
    for handlers, fn in ((bpy.app.handlers.load_pre, _let_go),
                         (bpy.app.handlers.depsgraph_update_post, _actions_changed)):
        if fn in handlers:
            handlers.remove(fn)
    forget_reedit()
    _seen.clear()
    del bpy.types.Action.aesthetic_stack


# -- reading an entry ---------------------------------------------------------------------------------------------
def values_of(entry) -> dict:
    """The entry's parameters by the operator's property names (plus only_selected, from its bones)."""
    group = getattr(entry, entry.edit)
    values = {name: getattr(group, name) for name in parameter_names(entry.edit)}
    values["only_selected"] = not entry.all_bones
    return values


def scope_of(obj, entry, settings) -> dict:
    """The entry's time scope as `EditOptions` fields: the frames recorded when it ran, while its Time setting is
    still the one it ran with; otherwise (changed in the panel, or an entry from a preset) read now from the scene's
    preview range or the selected keys (edit_ops.time_scope)."""
    recorded = json.loads(entry.scope) if entry.scope else None
    if recorded is not None and recorded.get("time_scope") == settings.time_scope:
        out = {}
        if recorded.get("frames") is not None:
            out["frames"] = tuple(tuple(pair) for pair in recorded["frames"])
        if recorded.get("key_frames") is not None:
            out["key_frames"] = {path: tuple(f) for path, f in recorded["key_frames"].items()}
        return out
    return edit_ops.time_scope(obj, settings.time_scope, bones_of(entry))


def recorded_scope(options, time_scope: str) -> dict:
    """What `insert` keeps of an edit's time scope, from the run options it ran with."""
    return {"time_scope": time_scope, "frames": [list(p) for p in options.frames] if options.frames else None,
            "key_frames": {k: list(v) for k, v in options.key_frames.items()} if options.key_frames else None}


def bones_of(entry) -> frozenset[str] | None:
    return None if entry.all_bones else frozenset(json.loads(entry.bones or "[]"))


def _offset_text(seconds: float) -> str:
    from . import preferences

    prefs = preferences.get()
    scene = bpy.context.scene
    if prefs is not None and prefs.offset_unit == 'FRAMES' and scene is not None:
        frames = seconds * scene.render.fps / scene.render.fps_base
        return f"{frames:.3g} frame{'' if abs(frames) == 1 else 's'}"
    return f"{seconds:.3g} s"


def describe(entry) -> str:
    """A short label for the list: the edit and its main value."""
    values = values_of(entry)
    main = {"succession": "offset", "amplitude": "factor", "extent": "factor", "tension": "value"}[entry.edit]
    text = f"{entry.edit.title()}"
    if entry.edit == "extent":
        text += f" {values['method'].title()}"
    if entry.edit == "succession":  # in the unit the preferences give offsets in (as the slider shows them)
        text += f" {_offset_text(values[main])}"
    else:
        text += f" {values[main]:.3g}"
    if values.get("target"):
        text += f" @ {values['target']}"
    if not entry.all_bones:
        n = len(bones_of(entry))
        text += f" ({n} bone{'' if n == 1 else 's'})"
    return text


def as_script_entry(entry, action_name: str, with_bones: bool) -> script.ScriptEntry:
    """The entry as a script's edit (a preset, an exported script). Its values are the panel's single-precision
    ones, written with the digits they hold (0.4, not 0.4000000059604645). A Preview Range entry keeps the frames it
    recorded (its action's frames, the span of them when an NLA strip repeats)."""
    values = {k: float(f"{v:.7g}") if isinstance(v, float) else v for k, v in values_of(entry).items()}
    del values["only_selected"]
    target = script.relative_target(values.pop("target"), action_name)
    bones = sorted(bones_of(entry)) if with_bones and not entry.all_bones else None
    recorded = json.loads(entry.scope) if entry.scope else {}
    frames = None
    if values.get("time_scope") == 'PREVIEW' and recorded.get("time_scope") == 'PREVIEW' and recorded.get("frames"):
        spans = recorded["frames"]
        frames = (float(min(a for a, _ in spans)), float(max(b for _, b in spans)))
    return script.ScriptEntry(entry.edit, target, bones, entry.enabled, values, frames=frames)


# -- finding the stack -------------------------------------------------------------------------------------------
def rig_playing(context, action, handle: int):
    """A rig playing this action slot: the active object if it does, else any object that does."""
    def plays(obj):
        ad = getattr(obj, "animation_data", None)
        return obj is not None and obj.type == 'ARMATURE' and ad is not None and ad.action == action and \
            ad.action_slot_handle == handle

    active = getattr(context, "active_object", None) if context is not None else None
    if plays(active):
        return active
    return next((o for o in bpy.data.objects if plays(o)), None)


def stack_of(action, slot):
    """The slot's stack as stored (it may be a copied action's, inherited: see `is_own`), or None. Read only."""
    if action is None or slot is None:
        return None
    group = compat.registered_group(action, "aesthetic_stack")
    return next((s for s in group.stacks if s.slot_handle == slot.handle), None) if group is not None else None


def is_own(action, stack) -> bool:
    return stack.base is not None and stack.base.get(BASE_OF) == action


def _remove(action, stack) -> None:
    stacks = action.aesthetic_stack.stacks
    for i, s in enumerate(stacks):
        if s == stack:
            stacks.remove(i)
            return


def broken(stack) -> bool:
    """Whether the stack's original or base action was deleted."""
    return stack.base is None or stack.original is None


def _mark_base(action, base) -> None:
    base[BASE_OF] = action


def own_stack(action, slot):
    """The slot's own stack, or None. A copied action's inherited stack becomes its own here (first use): the copy
    gets its own copy of the original and of the base, so the two actions never share them."""
    stack = stack_of(action, slot)
    if stack is None or is_own(action, stack):
        return stack
    if broken(stack):  # nothing to run on (Apply clears it; the next edit starts a new one)
        return None
    source_base, source_original = stack.base, stack.original
    original = originals.plain_copy(source_original, originals.suffixed(action, slot, "original"))
    originals.adopt(action, slot, original, stack.fingerprint)
    if source_base == source_original:
        base = original
    else:
        base = originals.plain_copy(source_base, originals.suffixed(action, slot, "before the stack"))
    _mark_base(action, base)
    stack.original, stack.base = original, base
    return stack


def _start(obj, base_copy=None):
    """A new stack for the rig's slot, on the kept original (taken now if there is none). Its base is the original
    when the keys are the original's, else `base_copy` (the keys before this edit, taken by `Recorder`)."""
    action, slot = obj.animation_data.action, obj.animation_data.action_slot
    original = originals.keep_now(action, slot)
    for old in [s for s in action.aesthetic_stack.stacks if s.slot_handle == slot.handle]:
        _remove(action, old)  # a stack whose original was deleted (see `broken`)
    stack = action.aesthetic_stack.stacks.add()
    stack.slot_handle = slot.handle
    stack.labelled = action.name
    stack.original = original
    stack.base = base_copy if base_copy is not None else original
    _mark_base(action, stack.base)
    return stack


def _keys_equal(action, slot, other) -> bool:
    cb = fa.channelbag_for_slot(action, slot)
    return fa.fingerprint(cb) == fa.fingerprint(fa.channelbag_for_slot(other, slot))


def _fresh_base(obj) -> object | None:
    """Before an edit on a slot with no stack: a copy of the keys as they are, when they are not the kept original's
    (edited by the release before the stack, or after Apply): they become the new stack's base. None otherwise."""
    action, slot = obj.animation_data.action, obj.animation_data.action_slot
    original = originals.original_of_action(action, slot)
    if original is None or fa.channelbag_for_slot(original, slot) is None or _keys_equal(action, slot, original):
        return None
    return originals.plain_copy(action, originals.suffixed(action, slot, "before the stack"))


def hand_edited(obj, stack, keep: dict | None = None) -> bool:
    """Whether the keys differ from what the stack last produced (bones renamed since are no hand edit: see
    `follow_renames`). `keep`: filled with the key arrays read (`fa.fingerprint`'s keep)."""
    if not stack.fingerprint:
        return False
    cb = fa.channelbag_of(obj)[1]
    return fa.fingerprint(cb, keep=keep) != stack.fingerprint and _renames(obj, stack, cb) is None


def _renames(obj, stack, cb) -> dict[str, str] | None:
    """{old: new} for bones renamed since the stack last ran, when the renames alone explain why the keys differ
    from its fingerprint (Blender renames the curves with the bone); otherwise None."""
    slot = obj.animation_data.action_slot
    base_cb = fa.channelbag_for_slot(stack.base, slot) if stack.base is not None else None
    if base_cb is None:
        return None
    try:
        renames = originals.renamed_bones(obj, cb, base_cb)
    except fa.MappingError:
        return None
    if not renames:
        return None
    back = {new: old for old, new in renames.items()}

    def before(path: str) -> str:
        bone, rest = originals.bone_and_rest(path)
        return fa.bone_path(back[bone], "")[:-1] + rest if bone in back else path

    return renames if fa.fingerprint(cb, path_of=before) == stack.fingerprint else None


def follow_renames(obj, stack) -> list[str]:
    """Bones renamed since the stack last ran: its base and original, and its entries' bones, take the new names,
    so the stack runs on as before. Returns notes (none when nothing was renamed)."""
    action, cb = fa.channelbag_of(obj)
    slot = obj.animation_data.action_slot
    base_cb = fa.channelbag_for_slot(stack.base, slot) if stack.base is not None else None
    bones = {b.name for b in obj.data.bones}
    if not stack.fingerprint or base_cb is None or all(  # no bone of the base is gone: nothing was renamed
            originals.bone_and_rest(fc.data_path)[0] in bones for fc in base_cb.fcurves
            if originals.bone_and_rest(fc.data_path)[0] is not None):
        return []
    if fa.fingerprint(cb) == stack.fingerprint:
        return []
    renames = _renames(obj, stack, cb)
    if not renames:
        return []
    for kept in {a for a in (stack.base, stack.original) if a is not None}:
        originals.apply_renames(kept, slot, fa.channelbag_for_slot(kept, slot), renames)
    with quiet():
        for entry in stack.entries:
            if not entry.all_bones:
                entry.bones = json.dumps(sorted(renames.get(b, b) for b in json.loads(entry.bones or "[]")))
    _record_keys(obj, stack)
    forget_reedit()
    return [f"the edit stack follows bone '{o}', renamed '{n}'" for o, n in renames.items()]


_seen: dict = {}  # (action name, slot handle) -> (the stack's fingerprint, hand edited?, when): for the panel
_SEEN_FOR = 5.0  # seconds a look is trusted when no depsgraph update said an action changed


def hand_edited_for_panel(obj, stack) -> bool:
    """`hand_edited` for the panel's redraws (each frame during playback): the keys are fingerprinted again only
    when an action changed (a depsgraph update; a frame change is none), the stack's fingerprint changed, or five
    seconds have passed."""
    key = (obj.animation_data.action.name, stack.slot_handle)
    seen = _seen.get(key)
    now = time.monotonic()
    if seen is not None and seen[0] == stack.fingerprint and now - seen[2] < _SEEN_FOR:
        return seen[1]
    result = hand_edited(obj, stack)
    _seen[key] = (stack.fingerprint, result, now)
    return result


def _record_keys(obj, stack) -> None:
    action, cb = fa.channelbag_of(obj)
    stack.fingerprint = fa.fingerprint(cb)
    originals.set_fingerprint(action, obj.animation_data.action_slot, stack.fingerprint)


# -- recording an edit: the one path for operators, live edits and scripts -----------------------------------------
class Recorder:
    """Made before an edit writes a rig's action (`_AestheticEdit.execute`, `LiveEdit`), committed after it: adds the
    edit as a stack entry. Before the edit it makes the slot's stack its own (a copied action) and, on a slot with no
    stack whose keys are not the kept original's, keeps them: they will be the new stack's base. Hand edits on a
    stack are found by keeping the original (`originals.keep` compares the keys with the fingerprint the stack
    recorded, and keeps them as `[hand edits]`): that copy becomes the base, the stack so far baked into it."""

    def __init__(self, obj) -> None:
        self.obj, self.base_copy, self.renamed = obj, None, []
        ad = getattr(obj, "animation_data", None)
        if ad is None or ad.action is None or ad.action_slot is None or ad.action.library is not None:
            self.obj = None
            return
        try:
            stack = own_stack(ad.action, ad.action_slot)
            if stack is None:
                self.base_copy = _fresh_base(obj)
            else:
                self.renamed = follow_renames(obj, stack)  # renamed bones are no hand edits: it takes the new names
        except fa.MappingError:
            self.obj = None

    def discard(self) -> None:
        """The edit failed or was cancelled: nothing is recorded and the copy taken is removed."""
        if self.base_copy is not None:
            bpy.data.actions.remove(self.base_copy)
            self.base_copy = None
        self.obj = None

    def commit(self, edit: str, values: dict, bones, changed: bool, mapping=None, scope: dict | None = None,
               last: bool = False) -> list[str]:
        """Add the entry (the edit as run, with its values by property name; `mapping` the edit's, to tell hand
        edits). `last`: the entry goes last whatever its stage (a live edit or slider: the result the user saw while
        dragging, on the keys as they were, is the result kept). Returns notes for the user."""
        obj, self.obj = self.obj, None
        if obj is None:
            return []
        renamed, self.renamed = self.renamed, []
        action, slot = obj.animation_data.action, obj.animation_data.action_slot
        stack = stack_of(action, slot)
        notes = []
        if stack is not None and broken(stack):
            notes.append("the edit stack whose original was deleted is replaced: this edit starts a new one on the "
                         "keys as they were")
            stack = None
        if stack is None and not changed:  # a neutral edit on an action with no stack keeps nothing, as before
            self.discard()
            return []
        hand = getattr(mapping, "kept_hand_edits", None) if stack is not None else None
        if stack is not None and hand is None and not changed and hand_edited(obj, stack):
            hand = originals.keep_copy(action, slot, "hand edits")  # a neutral edit kept no original to tell
        if stack is None:
            stack = _start(obj, self.base_copy)
        elif hand is not None:
            stack.entries.clear()
            stack.base = hand
            _mark_base(action, hand)
            stack.user_ordered = False
            notes.append("the edit stack was applied with your hand edits (its base is now "
                         f"'{hand.name}'), and this edit starts the stack again")
            action.aesthetic_stack.outcome = "Hand edits: " + notes[-1]  # the panel shows which way it went
        self.base_copy = None
        # An edit narrowed in time (preview range, selected keys) chose its transitions on the keys as they are now,
        # after every entry: it goes last, where those frames mean what they meant, not at its stage.
        narrowed = bool(scope and (scope.get("frames") or scope.get("key_frames")))
        values = profile.overrides(obj, values)  # the rig's root and arm chains as the edit used them, kept
        staged = _stage_index(stack, edit)
        if last and staged < len(stack.entries) and not narrowed:
            later = EDITS[stack.entries[staged].edit].bl_label
            notes.append(f"{EDITS[edit].bl_label} is kept last in the edit stack, as you saw it while dragging (at "
                         f"its stage, before {later}, it would give other keys: move it up to run it there)")
        at = insert(stack, edit, values, bones, scope=scope, at=len(stack.entries) if narrowed or last else None)
        if at < len(stack.entries) - 1:  # a stage before entries already there: the stack runs again in order
            try:
                notes += recompute(obj, check=False)
            except (fa.MappingError, ValueError, KeyError) as error:  # the keys are the edit's, run last
                stack.entries.move(at, len(stack.entries) - 1)
                stack.active = len(stack.entries) - 1
                _record_keys(obj, stack)
                notes.append(f"the edit stack could not run it at its stage ({edit_ops.message_of(error)}): it "
                             "stays last, where it ran")
        else:
            recorded = originals.fingerprint_of(action, slot) if changed else None
            if recorded:  # the edit's write recorded it (reading only the curves it wrote)
                stack.fingerprint = recorded
            else:
                _record_keys(obj, stack)
        stack.message = ""
        _remember(action, stack)
        return renamed + notes


def _stage_index(stack, edit: str) -> int:
    """Where a new entry of this edit goes: at its stage (after every entry of an earlier or the same stage), or at
    the end of a stack the user ordered."""
    entries = stack.entries
    at = len(entries)
    if not stack.user_ordered:
        rank = STAGES.index(edit)
        while at > 0 and STAGES.index(entries[at - 1].edit) > rank:
            at -= 1
    return at


def insert(stack, edit: str, values: dict, bones, at: int | None = None, scope: dict | None = None) -> int:
    """Add an entry with these values; where the stage order puts it (unless the user ordered the stack, then at
    the end), or at `at`. `scope`: the time scope as the edit ran ({"time_scope", "frames", "key_frames"}), kept so
    a recompute edits the same transitions whatever the preview range or key selection is by then. Returns its
    index."""
    entries = stack.entries
    if at is None:
        at = _stage_index(stack, edit)
    _quiet[0] += 1
    try:
        entry = entries.add()
        entry.edit = edit
        entry.all_bones = bones is None
        entry.bones = json.dumps(sorted(bones) if bones is not None else [])
        entry.scope = json.dumps(scope) if scope else ""
        group = getattr(entry, edit)
        for name in parameter_names(edit):
            if name in values:
                setattr(group, name, values[name])
        entry.name = describe(entry)
        entries.move(len(entries) - 1, at)
    finally:
        _quiet[0] -= 1
    stack.active = at
    return at


def quiet():
    """`with quiet():` set entry properties without recomputing (the stack's operators recompute once after)."""
    class _Quiet:
        def __enter__(self):
            _quiet[0] += 1

        def __exit__(self, *exc):
            _quiet[0] -= 1
    return _Quiet()


# -- recompute ---------------------------------------------------------------------------------------------------
# The re-edit session: what dragging one entry's slider reuses between recomputes. The engine's memo (derived
# results keyed by the content of their inputs, so a result is reused only when every input is the same to the bit)
# and the keys as they were before the active entry ran, with the signatures of the entries above it; they are used
# only when the keys are the stack's own last result (its fingerprint) and nothing above the active entry changed.
_reedit: dict = {"key": None}


def _signature(entry) -> tuple:
    return (entry.edit, entry.enabled, entry.all_bones, entry.bones, tuple(sorted(values_of(entry).items())))


def _state(action, cb, slot, read: dict | None = None) -> tuple:
    """Every curve's keys and selection, the tension and the structure (`read`: key arrays just read, by curve)."""
    read = read or {}
    curves = {(fc.data_path, fc.array_index): fa.curve_keys(fc, read.get((fc.data_path, fc.array_index)))
              for fc in cb.fcurves}
    return curves, fa.tension_entries(action, slot), fa.read_structure(action, slot)


_END_NOTES = ("end moved", "now runs to frame", "now plays action frames", "moved later to make room")


def _end_notes(notes: list[str], before: float, after: float) -> list[str]:
    """The entries' notes about the action's end said once, against the keys as they were before this run (each
    entry's own note measures from the keys it ran on, from the base up): nothing when the end did not move."""
    plain = [n for n in notes if not any(w in n for w in _END_NOTES)]
    if abs(after - before) < 1e-6:
        return plain
    last = {}
    for n in notes:  # of the strip and scene notes, the last entry's tells where things are now
        kind = next((w for w in _END_NOTES if w in n), None)
        if kind is not None and kind != "end moved":
            last[kind] = n
    moved = f"the action's end moved {abs(after - before):.1f} frame(s) {'later' if after > before else 'earlier'}, " \
            f"to frame {after:.1f}"
    return plain + [moved] + list(last.values())


def _end(cb) -> float:
    return max((fc.range()[1] for fc in cb.fcurves), default=0.0)


def _as_left(cb, state) -> None:
    """After a recompute: the curves the user locked keep their keys (edits leave locked curves alone, and so does
    the stack), and every curve keeps the selection its keys had, not the base's."""
    curves = state[0]
    for fc in cb.fcurves:
        kept = curves.get((fc.data_path, fc.array_index))
        if kept is None:
            continue
        if fc.lock:
            fa.set_curve_keys(fc, kept)
        else:
            fa.set_selection(fc, kept[1])


def _put_state(action, cb, slot, state, now: tuple | None = None) -> bool:
    """Put back a `_state`; `now`: the `_state` the action has (read since its last change), so only the key arrays
    that differ are written."""
    curves, tension, structure = state
    present = {(fc.data_path, fc.array_index): fc for fc in cb.fcurves}
    if set(present) != set(curves):
        return False
    for key, fc in present.items():
        fa.set_curve_keys(fc, curves[key], now[0].get(key) if now is not None else None)
    fa.set_tension_entries(action, slot, tension)
    fa.write_structure(action, structure, slot)
    return True


def _follow_rename(action, stack) -> None:
    """Targets are labels that start with the action's name: after the action is renamed they follow it."""
    old = stack.labelled
    if old and old != action.name:
        with quiet():
            for entry in stack.entries:
                group = getattr(entry, entry.edit)
                relative = script.relative_target(group.target, old)
                if relative != group.target or group.target == old:
                    group.target = script.absolute_target(relative, action.name) if relative else ""
    stack.labelled = action.name


def forget_reedit() -> None:
    _reedit.clear()
    _reedit["key"] = None


def recompute(obj, check: bool = True) -> list[str]:
    """Put the base's keys back and run the enabled entries in order; returns the notes. Raises HandEdited (keys
    changed by hand since the stack last ran, with `check`), fa.MappingError or ValueError; then the keys are as
    they were before the call."""
    action, cb = fa.channelbag_of(obj)
    slot = obj.animation_data.action_slot
    stack = own_stack(action, slot)
    if stack is None:
        if stack_of(action, slot) is not None:
            raise fa.MappingError(f"The edit stack's original of '{action.name}' was deleted, so the stack cannot "
                                  "run: Apply clears it and keeps the keys")
        raise fa.MappingError(f"Action '{action.name}' has no edit stack")
    renamed = follow_renames(obj, stack) if check else []
    read: dict = {}  # the key arrays the hand-edit check reads: the state to put back on failure reuses them
    if check and hand_edited(obj, stack, keep=read):
        raise HandEdited(f"The keys of '{action.name}' were changed by hand since the edit stack last ran: keep your "
                         "edits as the new original, or apply the stack, before changing the stack")
    source = fa.channelbag_for_slot(stack.base, slot) if stack.base is not None else None
    if source is None:
        raise fa.MappingError(f"The edit stack's base keys of '{action.name}' are missing (the action "
                              f"'{stack.base.name if stack.base else '?'}' was deleted or has no such slot)")
    _follow_rename(action, stack)
    key = (action.name, slot.handle, stack.base.name, stack.base.session_uid, obj.aesthetic_root,
           obj.aesthetic_arm_chains)  # entries with no root or arms of their own use the rig's
    if _reedit.get("key") != key:
        forget_reedit()
        _reedit.update(key=key, memo={}, at=0, signatures=(), state=None, notes=[], fingerprint="")
    r = _reedit
    signatures = [_signature(e) for e in stack.entries]
    before = _state(action, cb, slot, read)  # to put back if an entry fails
    end_before = _end(cb)
    notes, start = [], 0
    try:
        if check and r["state"] is not None and r["fingerprint"] == stack.fingerprint and \
                0 < r["at"] < len(signatures) and tuple(signatures[:r["at"]]) == r["signatures"] and \
                _put_state(action, cb, slot, r["state"], now=before):
            start, notes = r["at"], list(r["notes"])
        else:
            r["state"] = None
            fa.copy_channelbag(source, cb, known=read)
            originals.strips_as_kept(obj, action, slot)  # a strip an earlier run lengthened: as long as it was
            fa.set_tension_entries(action, slot, fa.tension_entries(stack.base, slot))
            fa.write_structure(action, fa.read_structure(stack.base, slot), slot)
        with memo.session(r["memo"]):
            for i in range(start, len(stack.entries)):
                entry = stack.entries[i]
                if i == stack.active and i > 0 and i != start:  # the entry a slider drags: keep what is above it
                    r.update(at=i, signatures=tuple(signatures[:i]), state=_state(action, cb, slot),
                             notes=list(notes))
                if not entry.enabled:
                    continue
                settings = _Settings(profile.overrides(obj, values_of(entry)))  # the rig's own root and arms
                edit = EDITS[entry.edit].make_edit(settings)
                pending = prepare(obj, [edit], edit_ops.edit_options(settings, bones_of(entry),
                                                                     scope=scope_of(obj, entry, settings)))
                notes += pending.commit(keep=False).notes
    except (fa.MappingError, ValueError, KeyError):
        _put_state(action, cb, slot, before) or fa.copy_channelbag(source, cb)
        forget_reedit()
        raise
    _as_left(cb, before)
    notes = _end_notes(notes, end_before, _end(cb))
    _record_keys(obj, stack)
    r["fingerprint"] = stack.fingerprint
    stack.message = ""
    _remember(action, stack)
    obj.update_tag(refresh={'OBJECT'})
    return renamed + notes


# -- apply, revert, hand edits -------------------------------------------------------------------------------------
def apply(obj) -> str:
    """Bake: the keys stay as they are, the stack is cleared (the kept original stays, for Revert)."""
    action, slot = obj.animation_data.action, obj.animation_data.action_slot
    stack = stack_of(action, slot)
    if stack is not None and broken(stack):  # its original was deleted
        _remove(action, stack)
        _record_keys_plain(obj)
        action.aesthetic_stack.outcome = (f"Cleared the edit stack of '{action.name}', whose original was deleted: "
                                          "its keys stay as they are")
        return action.aesthetic_stack.outcome
    stack = own_stack(action, slot)
    if stack is None:
        raise fa.MappingError(f"Action '{action.name}' has no edit stack to apply")
    n = len(stack.entries)
    hand = hand_edited(obj, stack)
    forget_reedit()
    if stack.base is not None and stack.base != stack.original and BASE_OF in stack.base:
        del stack.base[BASE_OF]  # baked keys from before the stack: kept as a plain fake-user action
    _remove(action, stack)
    _record_keys_plain(obj)
    text = f"Applied the edit stack of '{action.name}' ({n} edit{'s' if n != 1 else ''}): its keys are plain keys now"
    if hand:
        text += ", your hand edits included"
    action.aesthetic_stack.outcome = text + "; Revert still goes back to the original"
    return action.aesthetic_stack.outcome


def _record_keys_plain(obj) -> None:
    action, cb = fa.channelbag_of(obj)
    originals.set_fingerprint(action, obj.animation_data.action_slot, fa.fingerprint(cb))


def inherited_original(obj) -> bool:
    """Whether the rig's slot has a stack inherited through a copy of the action, with an original to revert to
    (read only: the copy takes its own copy of it at first use)."""
    ad = getattr(obj, "animation_data", None)
    if ad is None or ad.action is None or ad.action_slot is None:
        return False
    stack = stack_of(ad.action, ad.action_slot)
    return stack is not None and not is_own(ad.action, stack) and stack.original is not None


def keep_hand_edits(obj) -> str:
    """"Keep my edits as the new original": the keys as they are become the original and the base, and the stack
    runs again on top of them. The old original (and base) stay as fake-user actions, renamed."""
    action, slot = obj.animation_data.action, obj.animation_data.action_slot
    stack = own_stack(action, slot)
    if stack is None:
        raise fa.MappingError(f"Action '{action.name}' has no edit stack")
    if not hand_edited(obj, stack):  # the keys are the stack's own: keeping them would run the stack twice
        raise fa.MappingError(f"The keys of '{action.name}' are what its edit stack made (no hand edits): nothing "
                              "to keep; the stack and its original are left as they are")
    old = [a for a in (stack.original, stack.base) if a is not None]
    kept = []
    for a in old if old[0] != old[-1] else old[:1]:
        for name in (originals.OWNER_PROP, BASE_OF):
            if name in a:
                del a[name]
        a.name = originals.suffixed(action, slot, "previous original")
        a.use_fake_user = True
        kept.append(a.name)
    new = originals.plain_copy(action, originals.suffixed(action, slot, "original"))
    originals.adopt(action, slot, new)
    stack.original = stack.base = new
    _mark_base(action, new)
    _record_keys(obj, stack)
    notes = recompute(obj, check=False)
    text = (f"Kept your edits of '{action.name}' as its new original and ran the edit stack on top; the previous "
            f"original is kept as {', '.join(repr(k) for k in kept)}")
    action.aesthetic_stack.outcome = text + (f" ({'; '.join(notes)})" if notes else "")
    return action.aesthetic_stack.outcome


# -- entries added by the stack's own operators (add, duplicate, presets) ----------------------------------------
def add_entries(obj, entries: list[script.ScriptEntry], at: int | None = None, scopes: list | None = None
                ) -> list[str]:
    """Add script entries (a preset, a new or duplicated entry) to the rig's stack at `at` (default: the end),
    bones mapped by name (missing ones said; an entry left with no bone is skipped), and run the stack. Raises
    HandEdited, fa.MappingError or ValueError; then the stack and the keys are as they were."""
    action, cb = fa.channelbag_of(obj)
    slot = obj.animation_data.action_slot
    stack = own_stack(action, slot)
    stored = stack_of(action, slot)
    replaced = stack is None and stored is not None and broken(stored) and len(stored.entries) > 0
    had_original = originals.original_of_action(action, slot) is not None
    created = stack is None
    if created:
        stack = _start(obj, _fresh_base(obj))
        _record_keys(obj, stack)
    elif hand_edited(obj, stack):
        raise HandEdited(f"The keys of '{action.name}' were changed by hand since the edit stack last ran: keep your "
                         "edits as the new original, or apply the stack, before changing the stack")
    bones_here = {b.name for b in obj.data.bones}
    notes, added = [], 0
    at = len(stack.entries) if at is None else at
    for k, e in enumerate(entries):
        bones = None
        if e.bones is not None:
            present = sorted(b for b in e.bones if b in bones_here)
            missing = sorted(set(e.bones) - bones_here)
            if not present:
                notes.append(f"{e.edit} skipped: none of its bones is on '{obj.name}' ({', '.join(missing[:4])}"
                             f"{f' and {len(missing) - 4} more' if len(missing) > 4 else ''})"
                             if missing else f"{e.edit} skipped: it names no bone")
                continue
            if missing:
                notes.append(f"{e.edit}: no bones {', '.join(missing[:4])}{' ...' if len(missing) > 4 else ''} on "
                             f"'{obj.name}', edited the other {len(present)}")
            bones = frozenset(present)
        values = dict(e.properties, target=script.absolute_target(e.target, action.name))
        index = insert(stack, e.edit, values, bones, at=at + added,
                       scope=scopes[k] if scopes is not None else None)
        with quiet():
            stack.entries[index].enabled = e.enabled
        added += 1
    try:
        if entries and not added:  # nothing applies: the stack and the file stay as they were
            raise ValueError(f"none of its {len(entries)} edit(s) applies to '{obj.name}': " + "; ".join(notes))
        notes += recompute(obj, check=False)
    except (fa.MappingError, ValueError, KeyError):
        for _ in range(added):
            stack.entries.remove(at)
        stack.active = min(stack.active, max(len(stack.entries) - 1, 0))
        if created:
            base, original = stack.base, stack.original
            _remove(action, stack)
            if not len(action.aesthetic_stack.stacks) and not action.aesthetic_stack.outcome:
                compat.forget_registered_group(action, "aesthetic_stack")  # as it was: no stack stored
            if base is not None and base != original:
                bpy.data.actions.remove(base)
            if not had_original and original is not None:
                originals.release(action, slot, original)
        raise
    if replaced:  # as an edit's own entry does (`Recorder.commit`): said, never without a word
        notes.insert(0, "the edit stack whose original was deleted is replaced: these edits start a new one on the "
                        "keys as they were, which are its original now")
    return notes
