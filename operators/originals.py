# SPDX-License-Identifier: GPL-3.0-or-later
"""The kept originals: the way back to an action slot as it was just before its first aesthetic edit.

An original belongs to one action *and* one slot. Storage (plain ID properties; issue 10's edit stack will convert
them into its PropertyGroups):
- on the edited action, `aesthetic_originals`: `{"<slot.handle>": {"action": <Action>, "name": str, "owner": str,
  "fingerprint": str, "hand_edited": int, "nla": json}}`. `action` is a fake-user copy of the whole action taken just
  before the slot's first edit (`<action> [original]`, `<action> [original <slot>]` when the action has several
  slots); `name` and `owner` are its name and the edited action's name when it was kept (so a deleted original can
  be told from one inherited by a copy); `fingerprint` is the digest of the slot's keys recorded after each edit's
  write; `hand_edited` is set when an edit finds the keys changed since the last one; `nla` lists what the edits
  changed on NLA strips in tweak mode (the strip's action range, the later strips Blender pushed), as they were,
  with every other strip of the rig as it was (Blender syncs the strips of the same action on tweak exit).
- on each kept original, `aesthetic_original_of`: a pointer back to the action it is the original of. `action.copy()`
  copies the ID properties, so a copy of an edited action holds its source's entries; they are not its own (the
  original points back to the source) and are ignored: the copy takes its own original at its first edit.
- The older format, a single `aesthetic_original` pointer on the action, is read as the original of the assigned
  slot when it really is this action's (named `<action> [original]`, or no other action points to it); it is
  converted at the next edit. It has no fingerprint, so a restore from it always keeps the keys it replaces.

Restoring copies the original slot's keys back exactly, and puts the NLA strips back as they were. If the keys were
changed by hand after the last edit (or that cannot be told), the keys being replaced are first kept as a fake-user
copy `<action> [before restore]`. After a restore the slot *is* its original again, so the original is released (the
entry, and the fake-user copy unless something else uses it; undo brings both back): the next edit keeps a fresh
original, with any hand edits made after the restore in it. An edit that finds the keys changed by hand since the
last edit keeps them first as `<action> [hand edits]`. Bones renamed since the original was kept are followed: the
original's curves, groups, tension and pose record take the bones' new names (found by lining the original's curves
up with the current ones), or the restore refuses, changing nothing, when that cannot be told for sure.
"""

from __future__ import annotations

import json
import re

import bpy

from . import compat
from . import fcurve_adapter as fa

ORIGINALS_PROP = "aesthetic_originals"
OWNER_PROP = "aesthetic_original_of"
LEGACY_PROP = "aesthetic_original"
_PROPS_NOT_COPIED = (ORIGINALS_PROP, LEGACY_PROP, OWNER_PROP)
_UNKNOWN = 2  # hand_edited for an original converted from the older format: no fingerprint to tell
_BONE_PREFIX = re.compile(r'^pose\.bones\["((?:[^"\\]|\\.)*)"\](.*)$')


class NothingToRestore(fa.MappingError):
    """The slot has no kept original: for one rig of several a note, not an error."""


def _own_entry(action, slot):
    """This slot's entry, if it is this action's own (not inherited through `action.copy()`)."""
    store = action.get(ORIGINALS_PROP)
    entry = store.get(str(slot.handle)) if store is not None else None
    if entry is None:
        return None
    original = entry.get("action")
    if isinstance(original, bpy.types.Action) and original.get(OWNER_PROP) == action:
        return entry
    return None


def _legacy_original(action):
    """The single `aesthetic_original` pointer of the older format, if it really is this action's."""
    original = action.get(LEGACY_PROP)
    if not isinstance(original, bpy.types.Action):
        return None
    owner = original.get(OWNER_PROP)
    if owner is not None:
        return original if owner == action else None
    if original.name == f"{action.name} [original]":
        return original
    sharing = [a for a in bpy.data.actions if a != action and a.get(LEGACY_PROP) == original]
    return None if sharing else original


def _original_and_entry(action, slot):
    entry = _own_entry(action, slot)
    if entry is not None:
        return entry["action"], entry
    return _legacy_original(action), None


def has_original(obj) -> bool:
    """Whether the assigned action slot has a kept original to restore (read only, cheap enough to draw)."""
    ad = getattr(obj, "animation_data", None)
    if ad is None or ad.action is None or ad.action_slot is None:
        return False
    return _original_and_entry(ad.action, ad.action_slot)[0] is not None


def nothing_to_restore(obj) -> str | None:
    """Why the object's assigned slot has nothing to restore (for the poll and the report), or None if it has."""
    ad = getattr(obj, "animation_data", None)
    if ad is None or ad.action is None or ad.action_slot is None:
        return f"'{obj.name}' has no action"
    if has_original(obj):
        return None
    action, slot = ad.action, ad.action_slot
    store = action.get(ORIGINALS_PROP)
    entry = store.get(str(slot.handle)) if store is not None else None
    if entry is not None and entry.get("action") is None and entry.get("owner", action.name) == action.name:
        name = entry.get("name") or f"{action.name} [original]"
        return (f"The kept original of '{action.name}' ('{name}') is missing: it was deleted, so nothing can be "
                "restored")
    if LEGACY_PROP in action and action.get(LEGACY_PROP) is None:
        return (f"The kept original of '{action.name}' is missing (deleted): nothing can be restored")
    inherited = store is not None or LEGACY_PROP in action
    where = f" (slot '{slot.name_display}')" if len(action.slots) > 1 else ""
    if inherited:
        return (f"Action '{action.name}'{where} has not been edited since it was copied: nothing to restore (a copy "
                "takes its own original at its first edit)")
    return f"Action '{action.name}'{where} has not been edited: nothing to restore"


def original_of(obj):
    """The kept original action of the assigned slot, or None."""
    if not has_original(obj):
        return None
    return _original_and_entry(obj.animation_data.action, obj.animation_data.action_slot)[0]


def keep_copy(action, slot, what: str):
    """A fake-user copy of the action as it is now, named `<action> [what]` (the hand-edits copies)."""
    return _plain_copy(action, _suffixed(action, slot, what))


def _plain_copy(action, name: str):
    copy = action.copy()
    copy.name = name
    copy.use_fake_user = True
    for prop in _PROPS_NOT_COPIED:
        if prop in copy:
            del copy[prop]
    stacks = compat.registered_group(copy, "aesthetic_stack")  # the edit stack belongs to the edited action only
    if stacks is not None:
        stacks.stacks.clear()
    return copy


def _suffixed(action, slot, what: str) -> str:
    return f"{action.name} [{what}]" if len(action.slots) <= 1 else f"{action.name} [{what} {slot.name_display}]"


def _claim(action, slot, original, fingerprint: str = "", hand_edited: int = 0):
    """Make `original` this slot's own kept original (dropping entries inherited from another action)."""
    original[OWNER_PROP] = action
    store = action.get(ORIGINALS_PROP)
    store = store.to_dict() if store is not None else {}
    own = {k: v for k, v in store.items()
           if isinstance(v.get("action"), bpy.types.Action) and v["action"].get(OWNER_PROP) == action}
    own[str(slot.handle)] = {"action": original, "name": original.name, "owner": action.name,
                             "fingerprint": fingerprint, "hand_edited": hand_edited, "nla": "[]"}
    action[ORIGINALS_PROP] = own
    if LEGACY_PROP in action:
        del action[LEGACY_PROP]
    return action[ORIGINALS_PROP][str(slot.handle)]


def keep(mapping, notes: list[str] | None = None) -> bpy.types.Action:
    """Before an edit writes: keep the slot's original if it has none yet; keys changed by hand since the last edit
    are kept as `<action> [hand edits]` (said in `notes`). Returns the kept original."""
    notes = [] if notes is None else notes
    action, slot = mapping.action, mapping.slot
    original, entry = _original_and_entry(action, slot)
    if entry is not None:
        try:  # bones renamed since: the original follows (an unclear rename is refused at restore instead)
            notes += _follow_renames(mapping.obj, slot, mapping.channelbag, original)
        except fa.MappingError:
            pass
        mapping._keys_read.clear()
        mapping._written.clear()
        if entry.get("fingerprint") != fa.fingerprint(mapping.channelbag, keep=mapping._keys_read):
            entry["hand_edited"] = max(int(entry.get("hand_edited", 0)), 1)
            kept = keep_copy(action, slot, "hand edits")
            mapping.kept_hand_edits = kept  # the edit stack's base when the slot has a stack
            notes.append(f"the keys were changed by hand since the last aesthetic edit: they are kept as they were "
                         f"in '{kept.name}'")
        return original
    if original is not None:  # the older format, really this action's
        _claim(action, slot, original, hand_edited=_UNKNOWN)
        return original
    original = _plain_copy(action, _suffixed(action, slot, "original"))
    _claim(action, slot, original)
    return original


def keep_now(action, slot):
    """The slot's kept original, taking one now (a fake-user copy of the keys as they are) if it has none: for the
    edit stack, which needs an original before it first writes (a preset applied to an unedited action)."""
    original, entry = _original_and_entry(action, slot)
    if entry is not None:
        return original
    if original is not None:  # the older format, really this action's
        _claim(action, slot, original, hand_edited=_UNKNOWN)
        return original
    original = _plain_copy(action, _suffixed(action, slot, "original"))
    _claim(action, slot, original)
    return original


def adopt(action, slot, original, fingerprint: str = "") -> None:
    """Make `original` (an action holding the slot's keys) this slot's kept original: the edit stack's copy of a
    copied action's original, or the current keys kept as the new original."""
    _claim(action, slot, original, fingerprint=fingerprint)


def fingerprint_of(action, slot) -> str | None:
    """The fingerprint recorded after the slot's last edit, or None."""
    entry = _own_entry(action, slot)
    return entry.get("fingerprint") if entry is not None else None


def mark_hand_edited(action, slot) -> None:
    """The slot's keys hold hand edits the recorded fingerprint cannot tell (kept by a live edit's confirm): a
    restore keeps a copy of the keys it replaces."""
    entry = _own_entry(action, slot)
    if entry is not None:
        entry["hand_edited"] = max(int(entry.get("hand_edited", 0)), 1)


def set_fingerprint(action, slot, fingerprint: str) -> None:
    """Record the slot's keys as written by the aesthetic edits (the edit stack after a recompute)."""
    entry = _own_entry(action, slot)
    if entry is not None:
        entry["fingerprint"] = fingerprint


def suffixed(action, slot, what: str) -> str:
    """`<action> [what]`, or `<action> [what <slot>]` when the action has several slots."""
    return _suffixed(action, slot, what)


def plain_copy(action, name: str):
    """A fake-user copy of the action as it is now, without the kept-original records."""
    return _plain_copy(action, name)


def release(action, slot, original) -> None:
    """Forget the slot's kept original and remove its copy unless something else uses it (see `_release`)."""
    _release(action, slot, original)


def record(mapping) -> None:
    """After an edit's write: remember the slot's keys, so a later restore can tell hand edits from edits."""
    entry = _own_entry(mapping.action, mapping.slot)
    if entry is not None:  # curves not written since `keep` read them are not read again
        entry["fingerprint"] = fa.fingerprint(mapping.channelbag, known=mapping._keys_read, stale=mapping._written)


# -- NLA strips an edit changed in tweak mode -------------------------------------------------------------------
_ENDS_KEPT = 64  # the action ends the edits gave that a record remembers (a stack slider gives one per drag step)


def _span(s, start=None, end=None) -> dict:
    return dict(frame_start=s.frame_start if start is None else start, frame_end=s.frame_end if end is None else end,
                action_frame_start=s.action_frame_start, action_frame_end=s.action_frame_end, scale=s.scale,
                repeat=s.repeat)


def remember_strips(obj, track, strip, before: dict, moved: dict) -> None:
    """Record how the tweaked strip (its action range and scene range) and the later strips Blender pushed were
    before an edit changed them, unless an earlier edit since the original was kept already recorded them. Every
    other strip of the rig is recorded too (`others`), and the action end this edit gave (`ends`): when tweak mode is
    left Blender syncs the length of each strip playing the same action to the action's new end and pushes the strips
    after it along their tracks, which a restore puts back as well (see `_put_strips_back`)."""
    ad = obj.animation_data
    entry = _own_entry(ad.action, ad.action_slot)
    if entry is None:
        return
    records = json.loads(entry.get("nla", "[]"))
    mine = next((r for r in records if (r["object"], r["track"], r["strip"]) == (obj.name, track.name, strip.name)),
                None)
    if mine is None:  # the strips as they were just before this edit (the pushed ones: where they were)
        others = [dict(track=t.name, strip=s.name, **_span(s, *(moved.get(s.name, (None, None)) if t == track
                                                                 else (None, None))))
                  for t in ad.nla_tracks for s in t.strips if s != strip]
        mine = dict(object=obj.name, track=track.name, strip=strip.name, later={}, others=others, ends=[], **before)
        records.append(mine)
    for name, span in moved.items():
        mine["later"].setdefault(name, span)
    if "ends" in mine:
        mine["ends"] = [e for e in mine["ends"] if abs(e - strip.action_frame_end) > 1e-3][1 - _ENDS_KEPT:] + \
            [strip.action_frame_end]
    entry["nla"] = json.dumps(records)


def _put_strips_back(obj, action, entry) -> list[str]:
    """Put the strips an edit (or Blender, for it) changed back as the first record has them: the tweaked strip's
    action range; the other strips playing the same action, when their action range is one an edit gave (Blender
    synced it on tweak exit; another range was set by the animator: left, and said); the strips pushed along a track,
    when they only moved later (a strip moved earlier or resized since: left, and said)."""
    ad = obj.animation_data
    records = [r for r in (json.loads(entry.get("nla", "[]")) if entry is not None else []) if r["object"] == obj.name]
    ends = [e for r in records for e in r.get("ends", [])]
    first: dict = {}  # (track, strip) -> (its earliest record, whether a record's own tweaked strip)
    for r in records:
        first.setdefault((r["track"], r["strip"]), (r, True))
        others = r.get("others")
        if others is None:  # recorded before `others`: only the strips pushed along the tweaked strip's track
            others = [dict(track=r["track"], strip=n, frame_start=a, frame_end=b) for n, (a, b) in r["later"].items()]
        for o in others:
            first.setdefault((o["track"], o["strip"]), (o, False))
    found = {}
    for (t, n), (r, own) in first.items():
        track = ad.nla_tracks.get(t)
        strip = track.strips.get(n) if track is not None else None
        if strip is not None:
            found[t, n] = (track, strip, r, own)
    notes, left = [], []
    for (t, n), (track, strip, r, own) in found.items():  # lengths first, so the strips after them have room
        if strip.action != action or "action_frame_end" not in r:
            continue
        was = (r["action_frame_start"], r["action_frame_end"])
        now = (strip.action_frame_start, strip.action_frame_end)
        if max(abs(a - b) for a, b in zip(was, now)) < 1e-4:
            continue
        # An edit (or Blender's sync after it) only moves the end, to an end an edit gave, at the same scale and
        # repeats; anything else the animator set since, and is theirs to keep.
        ours = abs(now[0] - was[0]) < 1e-4 and any(abs(now[1] - e) < 1e-3 for e in ends) and \
            abs(strip.scale - r.get("scale", strip.scale)) < 1e-6 and \
            abs(strip.repeat - r.get("repeat", strip.repeat)) < 1e-6
        if not (ours or (own and "ends" not in r)):  # a record from before `ends` put its own strip back always
            left.append(f"the NLA strip '{n}' on track '{t}' plays action frames {now[0]:g}-{now[1]:g}, which no edit "
                        f"gave (changed since the edit): left as it is; before the first edit it played "
                        f"{was[0]:g}-{was[1]:g}")
            continue
        strip.action_frame_start, strip.action_frame_end = was
        if own:
            notes.append(f"the NLA strip '{n}' plays action frames {was[0]:g}-{was[1]:g} again, to scene frame "
                         f"{strip.frame_end:g}")
        else:  # Blender lengthened it when tweak mode was left
            notes.append(f"the NLA strip '{n}' on track '{t}', which plays the same action, plays action frames "
                         f"{was[0]:g}-{was[1]:g} again")
    back: dict[str, list] = {}
    for (t, n), (track, strip, r, own) in sorted(found.items(), key=lambda item: item[1][2]["frame_start"]):
        if own or abs(strip.frame_start - r["frame_start"]) < 1e-4:
            continue
        length = r["frame_end"] - r["frame_start"]
        if strip.frame_start < r["frame_start"] or abs(strip.frame_end - strip.frame_start - length) > 1e-3:
            left.append(f"the NLA strip '{n}' on track '{t}' was moved or resized since the edit: left at "
                        f"{strip.frame_start:g}-{strip.frame_end:g} (it was at {r['frame_start']:g}-"
                        f"{r['frame_end']:g})")
            continue
        strip.frame_start_ui = r["frame_start"]  # moves the strip, keeping its length (not into another strip)
        back.setdefault(t, []).append(strip)
    for t, strips in back.items():
        where = ", ".join(f"{s.name} ({s.frame_start:g}-{s.frame_end:g})" for s in strips)
        stuck = [s.name for s in strips if abs(s.frame_start - first[t, s.name][0]["frame_start"]) > 1e-4]
        what = "the strips after it on track" if any(r["track"] == t for r in records) else \
            "the strips Blender pushed along track"
        notes.append(f"{what} '{t}' are back where they were: {where}" if not stuck else
                     f"{what} '{t}' were moved back as far as there was room: {where}")
    return notes + left


def strips_as_kept(obj, action, slot) -> None:
    """The NLA strips an edit lengthened (in tweak mode) put back as the original had them, with the strips Blender
    pushed along the track: an edit stack's full run starts from the original, strips included (its entries
    lengthen them again as far as they need)."""
    _put_strips_back(obj, action, _own_entry(action, slot))


# -- bones renamed since the original was kept --------------------------------------------------------------------
def _bone_and_rest(data_path: str):
    match = _BONE_PREFIX.match(data_path)
    return (bpy.utils.unescape_identifier(match.group(1)), match.group(2)) if match else (None, None)


bone_and_rest = _bone_and_rest  # (bone, the rest of the path) of a pose bone's data path: for operators/stack.py


def _curves_by_bone(cb) -> dict[str, list[tuple[int, str, int]]]:
    out: dict[str, list] = {}
    for position, fc in enumerate(cb.fcurves):
        bone, rest = _bone_and_rest(fc.data_path)
        if bone is not None:
            out.setdefault(bone, []).append((position, rest, fc.array_index))
    return out


def renamed_bones(obj, current_cb, original_cb) -> dict[str, str]:
    """{old name: new name} for the bones of the original that no longer exist and were renamed: the curves of such
    a bone line up one-to-one (same properties and indices, in order) with the curves of exactly one current bone
    that the original lacks (Blender's rename keeps the curves' order, so their places break a tie). Raises
    fa.MappingError when a rename cannot be told for sure."""
    bones = {b.name for b in obj.data.bones}
    old, now = _curves_by_bone(original_cb), _curves_by_bone(current_cb)
    fresh = [b for b in now if b in bones and b not in old]
    found: dict[str, str] = {}
    for gone in (b for b in old if b not in bones):
        shape = [(rest, i) for _, rest, i in old[gone]]
        same = [b for b in fresh if [(rest, i) for _, rest, i in now[b]] == shape]
        if len(same) > 1:
            placed = [b for b in same if [p for p, *_ in now[b]] == [p for p, *_ in old[gone]]]
            same = placed if len(placed) == 1 else same
        if len(same) > 1:
            raise fa.MappingError(f"The kept original has keys for bone '{gone}', which no longer exists; it may have "
                                  f"been renamed to any of {', '.join(repr(b) for b in same)}: cannot tell which, so "
                                  "nothing was restored (rename the bone back, restore, then rename it again)")
        if same:
            found[gone] = same[0]
    targets = list(found.values())
    twice = sorted({b for b in targets if targets.count(b) > 1})
    if twice:
        olds = [o for o, n in found.items() if n in twice]
        raise fa.MappingError(f"The kept original's bones {', '.join(repr(o) for o in olds)} all line up with bone "
                              f"'{twice[0]}': cannot tell which was renamed, so nothing was restored")
    return found


def _renamed_keys(entries, renames: dict[str, str]):
    def path(p):
        bone, rest = _bone_and_rest(p)
        return fa.bone_path(renames[bone], "")[:-1] + rest if bone in renames else p

    return {path(k): v for k, v in entries.items()}


def _apply_renames(original, slot, original_cb, renames: dict[str, str]) -> list[str]:
    if not renames:
        return []
    for fc in original_cb.fcurves:
        bone, rest = _bone_and_rest(fc.data_path)
        if bone in renames:
            fc.data_path = fa.bone_path(renames[bone], "")[:-1] + rest
    for group in original_cb.groups:
        if group.name in renames and renames[group.name] not in original_cb.groups:
            group.name = renames[group.name]
    tension = fa.tension_entries(original, slot)
    if tension:
        fa.set_tension_entries(original, slot, _renamed_keys(tension, renames))
    structure = fa.read_structure(original, slot)
    if structure and isinstance(structure.get("tracks"), dict):
        structure["tracks"] = _renamed_keys(structure["tracks"], renames)
        fa.write_structure(original, structure, slot)
    return [f"bone '{o}' was renamed '{n}' since the original was kept: its original keys follow the new name"
            for o, n in renames.items()]


apply_renames = _apply_renames  # an action's curves, groups, tension and pose record take the bones' new names


def _follow_renames(obj, slot, current_cb, original) -> list[str]:
    source = fa.channelbag_for_slot(original, slot)
    if source is None:
        return []
    return _apply_renames(original, slot, source, renamed_bones(obj, current_cb, source))


# -- restore ------------------------------------------------------------------------------------------------------
class Restore:
    """A restore checked and ready (see `plan_restore`); `commit` writes it and returns the notes for the user."""

    def __init__(self, obj, action, cb, slot, original, entry, source, renames):
        self.obj, self.action, self.cb, self.slot = obj, action, cb, slot
        self.original, self.entry, self.source, self.renames = original, entry, source, renames

    def commit(self) -> list[str]:
        action, cb, slot, original, entry = self.action, self.cb, self.slot, self.original, self.entry
        notes = _apply_renames(original, slot, self.source, self.renames)
        now = fa.fingerprint(cb)
        if now != fa.fingerprint(self.source):
            if entry is None or entry.get("hand_edited") or entry.get("fingerprint") != now:
                kept = _plain_copy(action, _suffixed(action, slot, "before restore"))
                why = ("keys were changed by hand after an aesthetic edit" if entry is not None and
                       entry.get("hand_edited") != _UNKNOWN else
                       "the original was kept by an older version, which cannot tell hand edits from edits")
                notes.append(f"{why}: the keys before this restore are kept in '{kept.name}'")
        fa.copy_channelbag(self.source, cb)
        fa.set_tension_entries(action, slot, fa.tension_entries(original, slot))
        fa.write_structure(action, fa.read_structure(original, slot), slot)  # only this slot's record changes
        notes += _put_strips_back(self.obj, action, entry)
        _drop_stack(action, slot)
        _release(action, slot, original)
        self.obj.update_tag(refresh={'OBJECT'})
        return notes


def _drop_stack(action, slot) -> None:
    """The slot's edit stack (operators/stack.py) goes with the edits it recorded: Revert is this restore."""
    stacks = compat.registered_group(action, "aesthetic_stack")
    if stacks is None:
        return
    for i in reversed(range(len(stacks.stacks))):
        if stacks.stacks[i].slot_handle == slot.handle:
            stacks.stacks.remove(i)
    stacks.outcome = "Reverted: the original keys are back and the edit stack is cleared"


def plan_restore(obj) -> Restore:
    """Check that the object's assigned slot can be restored, changing nothing. Raises NothingToRestore (no kept
    original) or fa.MappingError."""
    action, cb = fa.channelbag_of(obj)
    slot = obj.animation_data.action_slot
    original, entry = _original_and_entry(action, slot)
    if original is None:
        raise NothingToRestore(nothing_to_restore(obj))
    source = fa.channelbag_for_slot(original, slot)
    if source is None and entry is None and len(original.slots):  # the older format kept one slot
        source = fa.channelbag_for_slot(original, original.slots[0])
    if source is None:
        raise fa.MappingError(f"The kept original '{original.name}' has no keys for slot '{slot.name_display}'")
    return Restore(obj, action, cb, slot, original, entry, source, renamed_bones(obj, cb, source))


def restore(obj) -> tuple[bpy.types.Action, list[str]]:
    """Put the keys (and tension, and NLA strips) of the assigned slot's kept original back, exactly, and release
    the original. Returns the action and notes for the user."""
    plan = plan_restore(obj)
    return plan.action, plan.commit()


def _release(action, slot, original) -> None:
    """After a restore the slot is its original again: forget the original, and remove its fake-user copy unless
    something other than copies of the action (holding entries that are not theirs) uses it."""
    store = action.get(ORIGINALS_PROP)
    if store is not None and str(slot.handle) in store:
        del store[str(slot.handle)]
        if not len(store):
            del action[ORIGINALS_PROP]
    if LEGACY_PROP in action:
        del action[LEGACY_PROP]
    if any(e is not None and e.get("action") == original for e in (action.get(ORIGINALS_PROP) or {}).values()):
        return  # the older format's one copy also serves another slot
    users = bpy.data.user_map(subset=[original]).get(original, set())
    if all(isinstance(u, bpy.types.Action) and _points_to(u, original) and not _stacked_on(u, original)
           for u in users):
        bpy.data.actions.remove(original)
    elif OWNER_PROP in original:
        del original[OWNER_PROP]


def _stacked_on(action, original) -> bool:
    """Whether an edit stack of the action (a copy's, inherited: operators/stack.py) still runs on the original."""
    stacks = compat.registered_group(action, "aesthetic_stack")
    return stacks is not None and any(s.original == original or s.base == original for s in stacks.stacks)


def _points_to(action, original) -> bool:
    store = action.get(ORIGINALS_PROP)
    if store is not None and any(e.get("action") == original for e in store.values()):
        return True
    return action.get(LEGACY_PROP) == original


def original_of_action(action, slot):
    """The kept original of one slot of an action, or None."""
    return _original_and_entry(action, slot)[0]
