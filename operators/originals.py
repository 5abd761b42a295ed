# SPDX-License-Identifier: GPL-3.0-or-later
"""The kept originals: the way back to an action slot as it was just before its first aesthetic edit.

An original belongs to one action *and* one slot. Storage (plain ID properties; issue 10's edit stack will convert
them into its PropertyGroups):
- on the edited action, `aesthetic_originals`: `{"<slot.handle>": {"action": <Action>, "fingerprint": str,
  "hand_edited": int}}`. `action` is a fake-user copy of the whole action taken just before the slot's first edit
  (`<action> [original]`, `<action> [original <slot>]` when the action has several slots); `fingerprint` is the
  digest of the slot's keys recorded after each edit's write; `hand_edited` is set when an edit finds the keys
  changed since the last one (so hand edits in between are not lost without a word at restore).
- on each kept original, `aesthetic_original_of`: a pointer back to the action it is the original of. `action.copy()`
  copies the ID properties, so a copy of an edited action holds its source's entries; they are not its own (the
  original points back to the source) and are ignored: the copy takes its own original at its first edit.
- The older format, a single `aesthetic_original` pointer on the action, is read as the original of the assigned
  slot when it really is this action's (named `<action> [original]`, or no other action points to it); it is
  converted at the next edit or restore. It has no fingerprint, so a restore from it always keeps the keys it
  replaces.

Restoring copies the original slot's keys back exactly. If the keys were changed by hand after the last edit (or
that cannot be told), the keys being replaced are first kept as a fake-user copy `<action> [before restore]`, and
the restore says so.
"""

from __future__ import annotations

import bpy

from . import fcurve_adapter as fa

ORIGINALS_PROP = "aesthetic_originals"
OWNER_PROP = "aesthetic_original_of"
LEGACY_PROP = "aesthetic_original"
_PROPS_NOT_COPIED = (ORIGINALS_PROP, LEGACY_PROP, OWNER_PROP)
_UNKNOWN = 2  # hand_edited for an original converted from the older format: no fingerprint to tell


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


def original_of(obj):
    """The kept original action of the assigned slot, or None."""
    if not has_original(obj):
        return None
    return _original_and_entry(obj.animation_data.action, obj.animation_data.action_slot)[0]


def _plain_copy(action, name: str):
    copy = action.copy()
    copy.name = name
    copy.use_fake_user = True
    for prop in _PROPS_NOT_COPIED:
        if prop in copy:
            del copy[prop]
    return copy


def _claim(action, slot, original, fingerprint: str = "", hand_edited: int = 0):
    """Make `original` this slot's own kept original (dropping entries inherited from another action)."""
    original[OWNER_PROP] = action
    store = action.get(ORIGINALS_PROP)
    store = store.to_dict() if store is not None else {}
    own = {k: v for k, v in store.items()
           if isinstance(v.get("action"), bpy.types.Action) and v["action"].get(OWNER_PROP) == action}
    own[str(slot.handle)] = {"action": original, "fingerprint": fingerprint, "hand_edited": hand_edited}
    action[ORIGINALS_PROP] = own
    if LEGACY_PROP in action:
        del action[LEGACY_PROP]
    return action[ORIGINALS_PROP][str(slot.handle)]


def keep(mapping) -> bpy.types.Action:
    """Before an edit writes: keep the slot's original if it has none yet, and note keys changed by hand since the
    last edit. Returns the kept original."""
    action, slot = mapping.action, mapping.slot
    original, entry = _original_and_entry(action, slot)
    if entry is not None:
        mapping._keys_read.clear()
        mapping._written.clear()
        if entry.get("fingerprint") != fa.fingerprint(mapping.channelbag, keep=mapping._keys_read):
            entry["hand_edited"] = max(int(entry.get("hand_edited", 0)), 1)
        return original
    if original is not None:  # the older format, really this action's
        _claim(action, slot, original, hand_edited=_UNKNOWN)
        return original
    suffix = " [original]" if len(action.slots) <= 1 else f" [original {slot.name_display}]"
    original = _plain_copy(action, action.name + suffix)
    _claim(action, slot, original)
    return original


def record(mapping) -> None:
    """After an edit's write: remember the slot's keys, so a later restore can tell hand edits from edits."""
    entry = _own_entry(mapping.action, mapping.slot)
    if entry is not None:  # curves not written since `keep` read them are not read again
        entry["fingerprint"] = fa.fingerprint(mapping.channelbag, known=mapping._keys_read, stale=mapping._written)


def restore(obj) -> tuple[bpy.types.Action, list[str]]:
    """Put the keys (and tension) of the assigned slot's kept original back into the slot, exactly.

    Returns the action and notes for the user. Keys changed by hand after the last edit are kept first in a
    fake-user copy `<action> [before restore]`."""
    action, cb = fa.channelbag_of(obj)
    slot = obj.animation_data.action_slot
    original, entry = _original_and_entry(action, slot)
    if original is None:
        inherited = action.get(ORIGINALS_PROP) is not None or action.get(LEGACY_PROP) is not None
        raise fa.MappingError(f"Action '{action.name}' has no kept original for slot '{slot.name_display}': it "
                              "has not been edited" + (" since it was copied (a copy takes its own original at "
                                                       "its first edit)" if inherited else ""))
    source = fa.channelbag_for_slot(original, slot)
    if source is None and entry is None and len(original.slots):  # the older format kept one slot
        source = fa.channelbag_for_slot(original, original.slots[0])
    if source is None:
        raise fa.MappingError(f"The kept original '{original.name}' has no keys for slot '{slot.name_display}'")
    notes = []
    now = fa.fingerprint(cb)
    if now != fa.fingerprint(source):
        if entry is None or entry.get("hand_edited") or entry.get("fingerprint") != now:
            kept = _plain_copy(action, f"{action.name} [before restore]")
            why = ("keys were changed by hand after an aesthetic edit" if entry is not None and
                   entry.get("hand_edited") != _UNKNOWN else
                   "the original was kept by an older version, which cannot tell hand edits from edits")
            notes.append(f"{why}: the keys before this restore are kept in '{kept.name}'")
    fa.copy_channelbag(source, cb)
    fa.set_tension_entries(action, slot, fa.tension_entries(original, slot))
    fa.write_structure(action, fa.read_structure(original, slot), slot)  # only this slot's record changes
    entry = _claim(action, slot, original, fingerprint=fa.fingerprint(cb))
    obj.update_tag(refresh={'OBJECT'})
    return action, notes


def original_of_action(action, slot):
    """The kept original of one slot of an action, or None."""
    return _original_and_entry(action, slot)[0]
