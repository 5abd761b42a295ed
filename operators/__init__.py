# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender operators. Each module ends in a `classes` tuple; they are registered here in order."""

import bpy

from . import contacts, edit_ops, modal_ops, preferences, profile, script_ops, sim_ops, stack, stack_ops

_modules = (preferences, profile, edit_ops, contacts, stack, stack_ops, script_ops, modal_ops, sim_ops)


def _classes():
    for module in _modules:
        yield from module.classes


def _one_line_tooltip(cls) -> None:
    """A docstring written over several lines is the tooltip as one line (Blender shows it as written, with the
    source's line breaks and indentation)."""
    doc = cls.__dict__.get("__doc__") or ""
    if "bl_description" not in cls.__dict__ and "\n" in doc.strip():
        cls.bl_description = " ".join(doc.split())


def register() -> None:
    for cls in _classes():
        _one_line_tooltip(cls)
        bpy.utils.register_class(cls)
    for module in _modules:  # properties on Blender's own types (the edit stack on Action, the rig profile)
        if hasattr(module, "register_properties"):
            module.register_properties()
    modal_ops.register_menus()
    preferences.register_keymaps()


def unregister() -> None:
    preferences.unregister_keymaps()
    modal_ops.unregister_menus()
    for module in reversed(_modules):
        if hasattr(module, "unregister_properties"):
            module.unregister_properties()
    for cls in reversed(list(_classes())):
        bpy.utils.unregister_class(cls)
