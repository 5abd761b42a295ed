# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender operators. Each module ends in a `classes` tuple; they are registered here in order."""

import bpy

from . import contacts, edit_ops, modal_ops, preferences, profile, sim_ops

_modules = (preferences, edit_ops, contacts, modal_ops, sim_ops)


def _classes():
    for module in _modules:
        yield from module.classes


def register() -> None:
    for cls in _classes():
        bpy.utils.register_class(cls)
    profile.register_properties()
    modal_ops.register_menus()
    preferences.register_keymaps()


def unregister() -> None:
    preferences.unregister_keymaps()
    modal_ops.unregister_menus()
    profile.unregister_properties()
    for cls in reversed(list(_classes())):
        bpy.utils.unregister_class(cls)
