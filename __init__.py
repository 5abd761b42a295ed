# SPDX-License-Identifier: GPL-3.0-or-later
"""Aesthetic Edits: Neff & Fiume's movement-property edits (succession, amplitude, extent, tension) for Blender.

The engine (`aesthetic_edits`) is pure numpy; this package root only registers the thin Blender layer, in an
explicit order, and unregisters it in reverse.
"""

from . import batch, operators, panels

_modules = (operators, panels, batch)


def register() -> None:
    for module in _modules:
        module.register()


def unregister() -> None:
    for module in reversed(_modules):
        module.unregister()
