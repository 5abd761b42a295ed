# SPDX-License-Identifier: GPL-3.0-or-later
"""What an action keeps as ID properties beside its keys, per action slot (part of the F-curve mapping,
`operators/fcurve_adapter.py`):

- `aesthetic_tension`: tension, which F-curves cannot hold, per slot: `{"slot:<slot.handle>": {data_path: {"frames":
  [...], "values": [...]}}}`, one value per key that ends a transition element, keyed by that key's frame (as float32,
  the frame Blender stores), so it travels with the keys when an edit retimes them. Entries keyed by a data path at
  the top level are the older, slot-less format: they are read for any slot that has none of its own.
- `aesthetic_structure`: per slot, the pose structure recorded by the last edit (JSON text), see `read_structure`.
- The kept originals, per action and slot: see `operators/originals.py` (`ORIGINAL_PROP`).
"""

from __future__ import annotations

import json

import numpy as np

TENSION_PROP = "aesthetic_tension"
STRUCTURE_PROP = "aesthetic_structure"
ORIGINAL_PROP = "aesthetic_original"


def _slot_key(slot) -> str:
    return f"slot:{slot.handle}"


def tension_entries(action, slot) -> dict:
    """The stored tension of one slot of the action: {data_path: {"frames": [...], "values": [...]}}."""
    stored = action.get(TENSION_PROP)
    if stored is None:
        return {}
    stored = stored.to_dict() if hasattr(stored, "to_dict") else dict(stored)
    own = stored.get(_slot_key(slot))
    if own is not None:
        return own
    return {k: v for k, v in stored.items() if not k.startswith("slot:")}  # the older, slot-less format


def set_tension_entries(action, slot, entries: dict) -> None:
    """Replace one slot's stored tension (other slots' are kept; the old slot-less entries go once this slot has
    its own and no other slot could still be reading them)."""
    stored = action.get(TENSION_PROP)
    data = (stored.to_dict() if hasattr(stored, "to_dict") else dict(stored)) if stored is not None else {}
    if len(action.slots) <= 1:
        data = {k: v for k, v in data.items() if k.startswith("slot:")}
    if entries:
        data[_slot_key(slot)] = entries
    else:
        data.pop(_slot_key(slot), None)
    if data:
        action[TENSION_PROP] = data
    elif TENSION_PROP in action:
        del action[TENSION_PROP]


def _tension_of_tracks(tracks) -> dict:
    """What is stored for the tracks' tension: each set value keyed by the frame (float32, as Blender keeps it) of
    the key that ends its transition element."""
    out = {}
    for track in tracks:
        keep = ~np.isnan(track.tension)
        if keep.any():
            frames = track.times[keep].astype(np.float32).astype(np.float64)
            out[track.dof.data_path] = {"frames": frames.tolist(), "values": track.tension[keep].tolist()}
    return out


def _structures(action) -> dict:
    """Every slot's recorded structure, {"slot:<handle>": structure}; the older single record is under "*"."""
    text = action.get(STRUCTURE_PROP)
    if not isinstance(text, str):
        return {}
    try:
        data = json.loads(text)
    except ValueError:
        return {}
    if not isinstance(data, dict):
        return {}
    if "slots" in data and isinstance(data["slots"], dict):
        return dict(data["slots"])
    return {"*": data} if "version" in data else {}


def read_structure(action, slot=None) -> dict | None:
    """The pose structure an earlier edit recorded for this slot of the action (None if there is none or it is
    unreadable). Without a slot: the record of the action's only recorded slot. A record from before structures
    were kept per slot is read for any slot (it is checked against the keys before it is used)."""
    records = _structures(action)
    if slot is not None:
        return records.get(_slot_key(slot), records.get("*"))
    return next(iter(records.values())) if len(records) == 1 else None


def write_structure(action, structure: dict | None, slot=None) -> None:
    """Record (or with None, forget) the pose structure of one slot, leaving the other slots' records alone."""
    records = {k: v for k, v in _structures(action).items() if k != "*"}
    key = _slot_key(slot) if slot is not None else "*"
    if structure is None:
        records.pop(key, None)
    else:
        records[key] = structure
    if records:
        action[STRUCTURE_PROP] = json.dumps({"slots": records}, separators=(",", ":"))
    elif STRUCTURE_PROP in action:
        del action[STRUCTURE_PROP]
