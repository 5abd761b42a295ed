# SPDX-License-Identifier: GPL-3.0-or-later
"""Demo section: the non-destructive edit stack (issue 10) and a picture of its effect.

Three edits are run out of stage order; the stack puts them in its order (amplitude, extent, succession) and the
action is always the original run through them. Toggling the entries shows each one's effect; Apply bakes the
result. The picture draws a few curves of the original, after each entry, and after Apply."""

from __future__ import annotations

from pathlib import Path

from .live import keys_of, same

EDITS = (("succession", dict(direction='FORWARD', offset=0.08)),
         ("amplitude", dict(factor=0.25, reference="open", channels="ROTATION_LOCATION")),
         ("extent", dict(method='SHOULDER', factor=0.5)))


def stack_section(bpy, obj, source, run, step, problems: list[str]) -> tuple[list, list[str]]:
    """Build the stack on a copy of `source`; returns the snapshot actions to plot and their labels."""
    action = source.copy()
    action.name = f"{source.name} stack"
    action.use_fake_user = True
    ad = obj.animation_data
    ad.action, ad.action_slot = action, action.slots[0]
    slot = ad.action_slot
    for op, props in EDITS:  # as a script or the panel would run them, in any order
        run(obj, op, **props)
    stack = next(s for s in action.aesthetic_stack.stacks if s.slot_handle == ad.action_slot_handle)
    order = [e.edit for e in stack.entries]
    step(f"the stack runs its entries in stage order: {' > '.join(order)} (they were run as "
         f"{' > '.join(op for op, _ in EDITS)})")
    if order != ["amplitude", "extent", "succession"]:
        problems.append(f"edit stack: entries in the order {order}, not the stage order")
    snapshots, labels = [], []

    def snap(label):
        copy = action.copy()
        copy.name = f"{action.name}: {label}"
        copy.aesthetic_stack.stacks.clear()  # a picture's copy, not another stack
        snapshots.append(copy)
        labels.append(label)

    for entry in stack.entries:
        entry.enabled = False  # each toggle recomputes the action from the original
    if not same(keys_of(action, slot), keys_of(source, source.slots[0])):
        problems.append("edit stack: every entry off did not give the original keys bit for bit")
    step("every entry off: the original, bit for bit: "
         f"{same(keys_of(action, slot), keys_of(source, source.slots[0]))}")
    snap("original (every entry off)")
    done = []
    for entry in stack.entries:
        entry.enabled = True
        done.append(entry.edit)
        snap(" + ".join(done))
    stacked = keys_of(action, slot)
    entry = stack.entries[0]
    entry.amplitude.factor = 0.6  # re-edit the first entry: the rest run again on its new result
    step(f"re-edited the amplitude entry to 0.6: the extent and succession entries ran again on top")
    entry.amplitude.factor = 0.25
    back = same(stacked, keys_of(action, slot))
    step(f"and back to 0.25: the same keys as before, bit for bit: {back}")
    if not back:
        problems.append("edit stack: re-editing an entry and back did not give the same keys")
    bpy.context.view_layer.objects.active = obj
    with bpy.context.temp_override(object=obj, active_object=obj):
        bpy.ops.aesthetic.stack_apply()
    applied = keys_of(action, slot)
    step(f"Apply: the stack is baked into plain keys ({len(action.aesthetic_stack.stacks)} stack left); "
         f"the keys are the stack's: {same(stacked, applied)}")
    if not same(stacked, applied):
        problems.append("edit stack: Apply changed the keys")
    snap("applied")
    return snapshots, labels


def forget(bpy, snapshots) -> None:
    for copy in snapshots:
        bpy.data.actions.remove(copy)


def picture(pictures, obj, snapshots, labels, path: Path) -> Path:
    pictures.curve_plot(obj, snapshots, [('pose.bones["chest"].rotation_quaternion', 3), ("upper_arm.L", "angle"),
                                         ('pose.bones["hips"].location', 0)],
                        str(path), labels=labels,
                        title="The edit stack on the Twitch: the original, after each entry (amplitude 0.25 about "
                              "'open', extent 0.5, succession 0.08 s), and after Apply (on the full stack's line)")
    return path
