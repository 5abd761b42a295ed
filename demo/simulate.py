# SPDX-License-Identifier: GPL-3.0-or-later
"""Demo section: the simulate pass (issue 11) on the bow, standing on its own feet with the reactive balance
controller, and an arm joint's reference and simulated curves at two tensions set by the Tension edit.

Called from demo/__main__.py with what the other sections use: `section(ext, bpy, obj, bow, bow_edit, out, step,
picture, summary, problems)`. Everything goes through the operators, as a batch script would."""

from __future__ import annotations

import numpy as np


def _simulate(bpy, obj, step, problems, **options) -> str | None:
    act = obj.animation_data.action
    shown = ", ".join(f"{k}={v!r}" for k, v in options.items())
    step(f"aesthetic.simulate({shown}) on '{act.name}'")
    try:
        with bpy.context.temp_override(object=obj, active_object=obj):
            bpy.ops.aesthetic.simulate(**options)
    except RuntimeError as error:
        problems.append(f"simulate on '{act.name}': {str(error).strip()}")
        print(f"         !! {problems[-1]}", flush=True)
        return None
    baked = obj.animation_data.action
    baked.use_fake_user = True
    return baked.name


def _report(ext, bpy, obj, tension=None, **options):
    """The simulate pass through the operator's own script entry point (`run`), for its figures; bakes as well."""
    defaults = dict(rate=1000, substeps=4, tension_scale=1.0, root_mode='PINNED', frame_start=0, frame_end=0,
                    bones="", character_mass=70.0, gravity_compensation=True, preroll=0.5, reduce_keys=False,
                    tolerance=0.5, assign=False)
    with bpy.context.temp_override(object=obj, active_object=obj):
        return ext.operators.sim_ops.run(bpy.context, dict(defaults, **options), tension=tension)


def _assign(obj, act):
    obj.animation_data.action = act
    obj.animation_data.action_slot = act.slots[0]


def _copy(obj, source, name):
    act = source.copy()
    act.name = name
    act.use_fake_user = True
    _assign(obj, act)
    return act


def section(ext, bpy, obj, bow, bow_edit, out, step, picture, summary, problems) -> None:
    from . import pictures

    # the edited bow (forward succession), standing on a floor, the lower body held by the balance controller
    _assign(obj, bow_edit)
    text, result = _report(ext, bpy, obj, root_mode='STANDING')
    step(text)
    name = _simulate(bpy, obj, step, problems, root_mode='STANDING')
    if name is not None:
        simulated = bpy.data.actions[name]
        end = float(bow_edit.frame_range[1])
        frames = np.round(np.linspace(1, end, 9)).astype(int)
        path = out / "bow_simulated_contact_sheet.png"
        pictures.contact_sheet(obj, [bow_edit, simulated], frames, str(path),
                               titles=["succession\n(kinematic)", "simulated,\nstanding"], view="three_quarter")
        picture(path)
        extra = result.extra
        summary.append(f"Simulated bow (standing): {extra['standing']}")
        if not extra["stayed_standing"]:
            problems.append(f"simulated bow: did not stay standing ({extra['standing']})")

    # an arm joint at two tensions, set on the transitions by the Tension edit
    figures = {}
    for label, value in (("relaxed", 0.1), ("stiff", 1.0)):
        _copy(obj, bow, f"Bow {label}")
        with bpy.context.temp_override(object=obj, active_object=obj, selected_pose_bones=list(obj.pose.bones)):
            bpy.ops.aesthetic.tension(only_selected=False, value=value, value_to=value)
        _, res = _report(ext, bpy, obj)
        i = res.bones.index("upper_arm.R")
        figures[label] = (value, res.error_rms[i], res.error_max[i])
        _simulate(bpy, obj, step, problems)
    path = out / "bow_arm_tension.png"
    simulated = [bpy.data.actions["Bow relaxed [simulated]"], bpy.data.actions["Bow stiff [simulated]"]]
    pictures.curve_plot(obj, [bow, *simulated],
                        [("upper_arm.R", "angle"), ("forearm.R", "angle"), ("hand.R", "angle")], str(path),
                        labels=["reference (keys)", "simulated, tension 0.1", "simulated, tension 1.0"],
                        title="Bow, right arm: the reference and the simulation at two tensions (deg from rest)")
    picture(path)
    line = ", ".join(f"tension {v:g}: {rms:.1f} deg RMS / {mx:.1f} max" for v, rms, mx in figures.values())
    step(f"upper_arm.R tracking: {line}")
    summary.append(f"Simulated bow, right upper arm: {line}")
    if figures["relaxed"][1] <= figures["stiff"][1]:
        problems.append("simulate: the relaxed arm tracks no worse than the stiff one")
    _assign(obj, bow_edit)
