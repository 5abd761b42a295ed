# SPDX-License-Identifier: GPL-3.0-or-later
"""The add-on's preferences (Edit > Preferences > Add-ons > Aesthetic Edits), keyed by the extension's package name,
and the slider hotkey they show.

- Offset unit: a succession's offset is dragged and typed in seconds (the paper's unit) or frames.
- Key pose tolerance: the default for edits started from the interface (the panel, the F3 search, a slider).
  Scripts and batch jobs keep the operators' documented default (4 degrees), so a script gives the same keys on any
  machine whatever its preferences.
- The slider hotkey: Shift Alt A opens the menu of the four live sliders in Pose mode, the Graph Editor and the Dope
  Sheet; rebind or turn it off here (or in Preferences > Keymap, where it is listed under those editors' names).
"""

from __future__ import annotations

import bpy
from bpy.props import EnumProperty, FloatProperty

ROOT = __package__.rpartition(".")[0]  # the extension's package: bl_ext.<repository>.aesthetic_edits
# (keymap name, space type) pairs where the hotkey lives
KEYMAPS = (("Pose", 'EMPTY'), ("Graph Editor", 'GRAPH_EDITOR'), ("Dopesheet", 'DOPESHEET_EDITOR'))
MENU = "AESTHETIC_MT_slide"
_keymap_items: list = []


class AestheticEditsPreferences(bpy.types.AddonPreferences):
    bl_idname = ROOT

    offset_unit: EnumProperty(name="Offset Unit", default='SECONDS', items=(
        ('SECONDS', "Seconds", "Succession offsets in seconds, as the paper gives them"),
        ('FRAMES', "Frames", "Succession offsets in frames of the scene's frame rate")),
        description="The unit a succession's offset is dragged and typed in on the live slider")
    tolerance: FloatProperty(name="Key Pose Tolerance", default=4.0, min=0.1, max=45.0,
                             description="Degrees a straight blend between found key poses may deviate: the default "
                                         "for edits started from the interface (scripts keep 4)")

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.prop(self, "offset_unit")
        layout.prop(self, "tolerance")
        layout.label(text="Slider hotkey (the menu of the live sliders):")
        kc = context.window_manager.keyconfigs.user
        for name, _ in KEYMAPS:
            km = kc.keymaps.get(name) if kc is not None else None
            item = next((i for i in km.keymap_items if i.idname == "wm.call_menu" and
                         getattr(i.properties, "name", "") == MENU), None) if km is not None else None
            if item is None:
                continue
            row = layout.row()
            row.label(text=name)
            row.prop(item, "active", text="")
            row.prop(item, "type", text="", full_event=True)


def get(context=None):
    """The preferences, or None when the extension is not enabled as an add-on (a bare import in a script)."""
    context = context or bpy.context
    addon = context.preferences.addons.get(ROOT) if context.preferences else None
    return addon.preferences if addon is not None else None


def apply_defaults(op, prefs) -> None:
    """An interface-started edit's key pose tolerance from the preferences, unless the caller set it."""
    if prefs is not None and hasattr(op, "tolerance") and not op.properties.is_property_set("tolerance"):
        op.tolerance = prefs.tolerance


def register_keymaps() -> None:
    kc = bpy.context.window_manager.keyconfigs.addon
    if kc is None:  # no key configuration (some background runs)
        return
    for name, space in KEYMAPS:
        km = kc.keymaps.new(name=name, space_type=space)
        item = km.keymap_items.new("wm.call_menu", 'A', 'PRESS', shift=True, alt=True)
        item.properties.name = MENU
        _keymap_items.append((km, item))


def unregister_keymaps() -> None:
    for km, item in _keymap_items:
        km.keymap_items.remove(item)
    _keymap_items.clear()


classes = (AestheticEditsPreferences,)
