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
from ..aesthetic_edits.properties import MovementProperty, apply_edits
from ..aesthetic_edits.representation import Script, build_action, recorded_structure
from . import fcurve_adapter as fa
from . import originals
from .contacts import with_contacts


@dataclass(frozen=True)
class EditOptions:
    label: str = ""  # the part of the action to edit, e.g. "Wave_0_1"; empty: all of it
    bones: frozenset[str] | None = None  # None: every bone
    key_poses: str = "AUTO"
    tolerance_deg: float = 4.0
    skip_unusable: bool = False
    contacts: bool = True  # keep planted feet and the action's user-set contacts (edits/contacts.py)


@dataclass
class EditResult:
    changed: int
    written: list[str]
    notes: list[str]
    poses: int

    def summary(self, what: str) -> str:
        if not self.changed:
            return f"{what}: nothing to change"
        extra = f" ({'; '.join(self.notes)})" if self.notes else ""
        return f"{what}: {len(self.written)} channel(s) edited over {self.poses} pose(s){extra}"


def apply_to_object(obj, edits: list[MovementProperty], options: EditOptions,
                    progress: Callable[[float], None] | None = None) -> EditResult:
    """Apply edits to the object's assigned action. Raises fa.MappingError or ValueError; then nothing changed.

    `progress`, if given, is called with the fraction done (reading, finding poses, editing, writing)."""
    step = progress or (lambda fraction: None)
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
    action = build_action(mapping.action.name, rep, mapping.markers, key_poses=options.key_poses,
                          tolerance=tolerance, structure=fa.read_structure(mapping.action))
    step(0.4)
    target = Target.parse(options.label, [action.name], options.bones)
    if target.action is not None and not target.matches_action(action.name):
        raise ValueError(f"'{options.label}' names action '{target.action}', but the action is '{action.name}'")
    if options.label and not target.pose_mask(action).any():
        raise ValueError(f"'{options.label}' matches no pose of '{action.name}' "
                         f"({len(action.poses)} poses, labels like {action.poses[0].label if action.poses else '-'})")
    edits = with_contacts(edits, mapping.action, options.contacts)
    reports = apply_edits(Script([action]), [(edit, target) for edit in edits])
    step(0.75)
    changed = [t for t in rep.tracks if t.keys_changed()]
    tension_changed = any(r.edit == "tension" and r.tracks_changed for r in reports)
    fa.check_writable(changed)  # values, times and handles: finite and storable as float32
    notes = mapping.notes + [n for r in reports for n in r.notes]
    if not changed and not tension_changed:
        return EditResult(0, [], notes, len(action.poses))
    originals.keep(mapping)
    written = fa.write(mapping)
    fa.write_structure(mapping.action, recorded_structure(action, options.key_poses, tolerance))
    originals.record(mapping)
    obj.update_tag(refresh={'OBJECT'})
    end = max((float(t.times[-1]) for t in changed), default=None)
    scene = obj.users_scene[0] if obj.users_scene else None
    if end is not None and scene is not None and end > scene.frame_end:
        notes.append(f"the motion now runs to frame {end:.1f}, past the scene's end ({scene.frame_end})")
    return EditResult(len(changed) + int(tension_changed), written, notes, len(action.poses))
