# SPDX-License-Identifier: GPL-3.0-or-later
"""The rig profile the sidebar shows: the joint a succession starts from and the arm chains extent moves, found the
way the edits find them, or the rig's own overrides.

The overrides are two properties on the armature object (`Object.aesthetic_root`, `Object.aesthetic_arm_chains`),
saved with the file. An edit uses them when its own Root Joint / Arm Chains field is empty, so a rig whose arms are
not found by name is set up once, not in every edit.
"""

from __future__ import annotations

from dataclasses import dataclass

import bpy
from bpy.props import StringProperty

from ..aesthetic_edits.limbs import LOOKED_FOR, ArmChain, check_chains, find_arm_chains
from . import fcurve_adapter as fa


@dataclass(frozen=True)
class Profile:
    roots: tuple[str, ...]  # the topmost animated joints: where a forward succession starts
    arms: tuple[ArmChain, ...]
    arms_overridden: bool
    root_overridden: bool
    warning: str | None  # what the user should fix, if anything


_cache: dict = {}


def overrides(obj, values: dict) -> dict:
    """An edit's values with the rig's overrides filled in where the edit's own fields are empty."""
    out = dict(values)
    for name, prop in (("root", "aesthetic_root"), ("arm_chains", "aesthetic_arm_chains")):
        own = getattr(obj, prop, "").strip() if obj is not None else ""
        if name in out and not str(out[name]).strip() and own:
            out[name] = own  # stripped, as the panel shows it
    return out


def _key(obj):
    ad = obj.animation_data
    action = ad.action if ad is not None else None
    count = 0
    if action is not None:
        try:
            count = len(fa.channelbag_of(obj)[1].fcurves)
        except fa.MappingError:
            count = -1
    names = hash(tuple((b.name, b.parent.name if b.parent else "") for b in obj.data.bones))  # renames, reparents
    return (obj.as_pointer(), obj.data.as_pointer(), names, action.as_pointer() if action else 0,
            count, obj.aesthetic_root, obj.aesthetic_arm_chains)


def rig_profile(obj) -> Profile:
    """The profile of an armature, kept until its bones, action, curves or overrides change (the sidebar draws it
    on every redraw)."""
    key = _key(obj)
    if key in _cache:
        return _cache[key]
    from .edit_ops import parse_arm_chains  # the Arm Chains field's own parser

    skeleton = fa.read_skeleton(obj)
    animated = []
    try:
        _, cb = fa.channelbag_of(obj)
        animated = sorted({b for b in (fa.bone_of_path(fc.data_path)[0] for fc in cb.fcurves) if b in skeleton})
    except fa.MappingError:
        pass
    warning = None
    root_over = bool(obj.aesthetic_root.strip())
    if root_over:
        roots = (obj.aesthetic_root.strip(),)
        if roots[0] not in skeleton:
            warning = f"The root joint '{roots[0]}' is not a bone of '{obj.name}'"
    else:
        depths = skeleton.depths(animated) if animated else {}
        roots = tuple(n for n, d in depths.items() if d == 0)
    arms_over = bool(obj.aesthetic_arm_chains.strip())
    arms: tuple = ()
    try:
        arms = tuple(parse_arm_chains(obj.aesthetic_arm_chains) if arms_over else find_arm_chains(skeleton))
        if arms_over:  # as Extent checks them: the chains given (those found by name run as found, a collar too)
            check_chains(skeleton, list(arms), set(animated))
    except (ValueError, KeyError) as error:
        warning = warning or f"Arm Chains: {error.args[0] if error.args else error}"
    if not arms and warning is None:
        warning = (f"No arm chains found by name (looked for {LOOKED_FOR}): Extent needs them. Name them in "
                   "Arm Chains below")
    if len(_cache) > 64:
        _cache.clear()
    _cache[key] = Profile(roots, arms, arms_over, root_over, warning)
    return _cache[key]


def register_properties() -> None:
    bpy.types.Object.aesthetic_root = StringProperty(
        name="Root Joint", default="",
        description="The joint successions start from on this rig when the edit names none (empty: the topmost "
                    "animated joints)")
    bpy.types.Object.aesthetic_arm_chains = StringProperty(
        name="Arm Chains", default="",
        description="This rig's arms when they are not found by name: 'upper, forearm, hand' per arm, arms "
                    "separated by ';', used by Extent when the edit names none")


def unregister_properties() -> None:
    del bpy.types.Object.aesthetic_arm_chains
    del bpy.types.Object.aesthetic_root
    _cache.clear()


classes = ()
