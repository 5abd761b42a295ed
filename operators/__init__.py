# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender operators. Each module ends in a `classes` tuple; they are registered here in order."""

import bpy

from . import contacts, edit_ops

_modules = (edit_ops, contacts)


def _classes():
    for module in _modules:
        yield from module.classes


def register() -> None:
    for cls in _classes():
        bpy.utils.register_class(cls)


def unregister() -> None:
    for cls in reversed(list(_classes())):
        bpy.utils.unregister_class(cls)
