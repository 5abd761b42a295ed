# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender operators. Each module ends in a `classes` tuple; they are registered here in order."""

import bpy

from . import contacts, edit_ops, stack, stack_ops

_modules = (edit_ops, contacts, stack, stack_ops)


def _classes():
    for module in _modules:
        yield from module.classes


def register() -> None:
    for cls in _classes():
        bpy.utils.register_class(cls)
    for module in _modules:  # properties on Blender's own types (the edit stack on Action)
        if hasattr(module, "register_properties"):
            module.register_properties()


def unregister() -> None:
    for module in reversed(_modules):
        if hasattr(module, "unregister_properties"):
            module.unregister_properties()
    for cls in reversed(list(_classes())):
        bpy.utils.unregister_class(cls)
