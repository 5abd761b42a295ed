# SPDX-License-Identifier: GPL-3.0-or-later
"""The live modal sliders: `aesthetic.succession_slide`, `.amplitude_slide`, `.extent_slide`, `.tension_slide`.

Drag the mouse and the edit changes live, the way Blender's Graph Editor and pose slider tools behave: the slider's
logic is `slider.Slider` (no bpy), the recompute is `live.LiveEdit`; the operators are a thin layer that forwards
Blender's events to a `SlideTool` and draws it. Each slide operator is its edit operator with `invoke` and `modal`
added, so its properties, its `execute` (what the redo panel, F9, runs from the keys the edit started from) and its
script name stay the edit's own.
"""

from __future__ import annotations


import bpy

from . import compat, edit_ops, preferences
from . import fcurve_adapter as fa
from .live import EDITS, LiveEdit, properties_of
from .slider import CANCEL, CHANGED, CONFIRM, PASS, Parameter, Slider

# Per edit: the parameters a slide drags, in Tab order, and the value each starts from (the edit's neutral value,
# so a drag starts from the motion as it is; None keeps the operator's value).
SLID = {
    "succession": (("offset", 0.0), ("direction", None)),
    "amplitude": (("factor", 1.0),),
    "extent": (("factor", 1.0), ("method", None)),
    "tension": (("value", None),),
}
STEPS = {"factor": 0.1, "value": 0.1, "offset": 0.05}  # Ctrl snaps to these (an offset in frames: whole frames)
_ICONS = {"Enter": 'EVENT_RETURN', "Esc": 'EVENT_ESC', "Tab": 'EVENT_TAB', "E": 'EVENT_E', "Shift": 'EVENT_SHIFT',
          "Ctrl": 'EVENT_CTRL'}


def parameters_of(edit: str, fps: float, frames: bool) -> list[Parameter]:
    """The slider parameters of an edit, with the operator's own limits (its soft range is the 300 px drag);
    an offset in seconds is shown in frames when `frames` (the add-on's preference)."""
    props = properties_of(edit)
    out = []
    for name, _ in SLID[edit]:
        p = props[name]
        if p.type == 'ENUM':
            out.append(Parameter(name, p.name, items=tuple((i.identifier, i.name) for i in p.enum_items)))
            continue
        scale, unit, step, digits = 1.0, "", STEPS.get(name, 0.1), 2
        if p.unit in ('TIME', 'TIME_ABSOLUTE'):  # seconds (RNA reports TIME_ABSOLUTE for either)
            scale, unit, step, digits = (fps, "frames", 1.0, 1) if frames else (1.0, "s", step, 2)
        out.append(Parameter(name, p.name, soft_min=p.soft_min * scale, soft_max=p.soft_max * scale,
                             hard_min=p.hard_min * scale, hard_max=p.hard_max * scale, step=step, unit=unit,
                             scale=scale, digits=digits))
    return out


class SlideTool:
    """One live drag of one edit on one rig: the slider, the live edit, and what the user sees.

    `SlideTool(obj, edit, properties, mouse_x, ui_scale=1, fps=24, frames=False)` starts the live edit with the
    operator's `properties` (the slid parameters at their start values); `handle(event)` returns what the operator
    does next: 'RUNNING_MODAL', 'PASS_THROUGH', 'FINISHED' (confirmed: the edit's values are in `values`) or
    'CANCELLED' (the keys are back, bit for bit). A value the edit refuses is reported in `message` and the keys stay
    as the last good value left them."""

    def __init__(self, obj, edit: str, properties: dict, mouse_x: float, *, ui_scale: float = 1.0, fps: float = 24.0,
                 frames: bool = False) -> None:
        self.edit = edit
        starts = {name: start for name, start in SLID[edit] if start is not None}
        if edit == "succession":  # per-pose offsets would override the offset the slider drags
            starts["offsets"] = ""
        if edit == "tension" and "value" not in properties:
            held = _uniform_tension(obj, properties.get("only_selected", True))
            if held is not None:  # the tension the transitions have: the slider starts from no change
                starts["value"] = held
        values = {**properties, **starts}
        self.live = LiveEdit(obj, edit, **values)
        self.slider = Slider(parameters_of(edit, fps, frames), {name: self.live.properties[name]
                                                                 for name, _ in SLID[edit]}, ui_scale=ui_scale)
        self.slider.start(mouse_x)
        self._starts = dict(self.slider.values)
        self.message = ""
        self.on_change = None  # called after each recompute (the operator redraws the header and the status bar)

    @property
    def values(self) -> dict:
        """Every property of the edit as the live edit has it now (what the operator stores for the redo panel)."""
        return dict(self.live.properties)

    def handle(self, event) -> str:
        answer = self.slider.handle(event)
        if answer == CONFIRM and self.slider.values == self._starts:  # never moved (or moved back): nothing to keep
            self.live.cancel()
            self.message = ""
            return 'CANCELLED'
        if answer == CONFIRM:
            self.live.confirm(undo_push=False)  # the operator's UNDO option makes the one undo step
            return 'FINISHED'
        if answer == CANCEL:
            self.live.cancel()
            return 'CANCELLED'
        if answer == PASS:
            return 'PASS_THROUGH'
        if answer == CHANGED:
            name = self.slider.parameter.name
            try:
                self.live.update(**{name: self.slider.values[name]})
                self.message = ""
            except ValueError as error:  # the keys stay as the last good value left them
                self.message = str(error)
                self.slider.values[name] = self.live.properties[name]
            except RuntimeError as error:  # keys changed under the slider, or the rig went away (undo, reload)
                self.message = str(error).split(":")[0]
                if not self.live.finished:
                    self.live.cancel()  # back as before the slider; keys changed by hand kept as a copy
                    self.message = "; ".join([f"the slider stopped: {self.message}"] + self.live.notes)
                return 'CANCELLED'

        if self.on_change is not None:
            self.on_change()
        return 'RUNNING_MODAL'

    def header_text(self) -> str:
        name, edit = self.slider.parameter.label, edit_label(self.edit)
        text = f"{edit if name == edit else f'{edit} {name}'}: {self.slider.text()}"  # (not "Tension Tension")
        return f"{text}   ({self.message})" if self.message else text


def _uniform_tension(obj, only_selected: bool) -> float | None:
    """The tension every transition of the bones a tension slider edits has, if they all have one and the same
    (set by an earlier tension edit), else None."""
    try:
        action, _ = fa.channelbag_of(obj)
    except fa.MappingError:
        return None
    chosen = {pb.name for pb in obj.pose.bones if compat.pose_bone_selected(pb)} if only_selected else None
    values = set()
    for path, entry in fa.tension_entries(action, obj.animation_data.action_slot).items():
        bone, _ = fa.bone_of_path(path)
        if chosen is None or bone in chosen:
            values.update(float(v) for v in entry.get("values", ()))
    return values.pop() if len(values) == 1 else None


def edit_label(edit: str) -> str:
    return EDITS[edit].bl_label


def default_time_scope(context, obj, bones) -> str:
    """The time scope an animator expects from where the slider starts: in the Graph Editor or Dope Sheet the
    selected keys (when some are), otherwise the preview range when it is on, otherwise the whole action."""
    area = getattr(context, "area", None)
    if area is not None and area.type in ('GRAPH_EDITOR', 'DOPESHEET_EDITOR'):
        try:
            if fa.selected_key_frames(obj, bones):
                return 'SELECTED_KEYS'
        except fa.MappingError:
            pass
    scene = context.scene
    return 'PREVIEW' if scene is not None and scene.use_preview_range else 'ACTION'


class _Slide:
    """`invoke` and `modal` of a slide operator; the class it is mixed into gives the properties and `execute`."""

    bl_options = {'REGISTER', 'UNDO', 'BLOCKING', 'GRAB_CURSOR_X'}
    edit = ""
    records_last = True  # its stack entry goes last, where the drag showed it (also when F9 runs execute again)

    def rigs(self, context):
        """The active armature only: a slider (and its redo) edits one rig."""
        obj = edit_ops._armature(context)
        return [(rig, bones) for rig, bones in edit_ops.rigs_of(context, self.only_selected) if rig == obj]

    def invoke(self, context, event):
        obj = edit_ops._armature(context)
        rigs = self.rigs(context)
        if obj is None or not rigs:
            others = [rig.name for rig, _ in edit_ops.rigs_of(context, True) if rig != obj]
            self.report({'ERROR'}, f"The slider edits the active armature '{obj.name}': select some of its pose "
                                   f"bones (bones are selected on {', '.join(others)})" if obj is not None and others
                        else "No pose bones selected: select the bones to edit (in Pose mode)")
            return {'CANCELLED'}
        prefs = preferences.get(context)
        preferences.apply_defaults(self, prefs)
        bones = rigs[0][1]
        if not self.properties.is_property_set("time_scope"):
            self.time_scope = default_time_scope(context, obj, bones)
        values = {name: getattr(self, name) for name in properties_of(self.edit)}
        scale = (context.preferences.system.ui_scale if context.preferences else 0.0) or 1.0  # (0 with no window)
        fps = context.scene.render.fps / context.scene.render.fps_base
        try:
            tool = SlideTool(obj, self.edit, values, event.mouse_x, ui_scale=scale, fps=fps,
                             frames=prefs is not None and prefs.offset_unit == 'FRAMES')
        except (fa.MappingError, ValueError, RuntimeError) as error:
            self.report({'ERROR'}, edit_ops.message_of(error))
            return {'CANCELLED'}
        if len(edit_ops.rigs_of(context, self.only_selected)) > 1:
            self.report({'WARNING'}, f"The slider edits '{obj.name}' only; other rigs with selected bones are left")
        self._tool = tool
        self._ui = _Drawing(context, tool)
        tool.on_change = self._ui.refresh
        context.window_manager.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        tool = self._tool
        try:
            answer = tool.handle(event)
        except RuntimeError as error:  # the rig or its action went away (undo, reload): nothing more is touched
            self._ui.end()
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}
        if answer in ('FINISHED', 'CANCELLED'):
            self._ui.end()
            if answer == 'CANCELLED' and tool.message:
                self.report({'WARNING'}, tool.message)
                return {answer}
            if answer == 'FINISHED':
                for name, value in tool.values.items():  # the redo panel (F9) re-runs execute with these
                    setattr(self, name, value)
                notes = tool.live.notes
                values = ", ".join(f"{p.label} {p.text(tool.values[p.name])}" for p in tool.slider.parameters)
                self.report({'WARNING'} if notes else {'INFO'}, f"{self.bl_label}: {values}" + (
                    f" ({'; '.join(notes)})" if notes else ""))  # the values kept, and what to know about them
            elif tool.live.notes:
                self.report({'WARNING'}, "; ".join(tool.live.notes))
        return {answer}


class _Drawing:
    """The slider bar in the area's header, the status bar's keys, the header text; nothing in background mode."""

    def __init__(self, context, tool: SlideTool) -> None:
        self.tool = tool
        self.area = getattr(context, "area", None)
        self.workspace = getattr(context, "workspace", None)
        self.handle = self.space = None
        if self.area is None or bpy.app.background:
            return
        space = type(self.area.spaces.active)
        self.space = space
        self.handle = space.draw_handler_add(_draw_header, (self, ), 'HEADER', 'POST_PIXEL')
        window = getattr(context, "window", None)
        if window is not None:
            window.cursor_modal_set('SCROLL_X')
        self.window = window
        self.refresh()

    def refresh(self) -> None:
        if self.area is None or bpy.app.background:
            return
        self.area.header_text_set(" ")  # the bar is drawn over an empty header, as Blender's sliders do
        if self.workspace is not None:
            self.workspace.status_text_set(self._status)
        self.area.tag_redraw()

    def _status(self, header, context) -> None:
        """The status bar's draw while the slider runs (`status_text_set` puts it in place of the status bar
        header's own `draw(self, context)`): its items drawn on the header's layout."""
        layout = header.layout
        for key, text in self.tool.slider.status():
            icon = _ICONS.get(key)
            layout.label(text=text if icon else f"{key}: {text}", icon=icon or 'NONE')
        if self.tool.message:
            layout.label(text=self.tool.message, icon='ERROR')

    def end(self) -> None:
        if self.area is None or bpy.app.background:
            return
        if self.handle is not None:
            self.space.draw_handler_remove(self.handle, 'HEADER')
            self.handle = None
        self.area.header_text_set(None)
        if self.workspace is not None:
            self.workspace.status_text_set(None)
        if self.window is not None:
            self.window.cursor_modal_restore()
        self.area.tag_redraw()


def _draw_header(drawing: _Drawing) -> None:
    if bpy.context.area != drawing.area:  # the handler runs for every header of this editor type
        return
    from . import slider_draw  # gpu and blf: only where something is drawn

    slider_draw.draw(drawing.tool.slider, drawing.tool.header_text(), bpy.context.region)


_NOT_COPIED = {"__module__", "__doc__", "__dict__", "__weakref__", "bl_idname", "bl_label", "bl_rna", "bl_options",
               "__annotations__"}


def _slide_class(base, edit: str):
    """The edit operator's own properties and methods, with `invoke` and `modal` of `_Slide`. Built from the edit
    class's contents, not as its subclass: Blender loses track of a registered operator class that is subclassed by
    another registered one."""
    name = f"AESTHETIC_OT_{edit}_slide"
    doc = (f"Drag to change the {base.bl_label.lower()} live (Shift precision, Ctrl snap, E overshoot, type a "
           f"value, Tab next parameter; Enter confirms, Esc restores the keys): {base.__doc__[0].lower()}"
           f"{base.__doc__[1:]}")
    own = {k: v for k, v in vars(base).items() if k not in _NOT_COPIED}
    annotations = edit_ops.property_definitions(base)
    return type(name, (_Slide, edit_ops._AestheticEdit, bpy.types.Operator), {
        **own, "__doc__": doc, "__annotations__": annotations, "bl_idname": f"aesthetic.{edit}_slide",
        "bl_label": f"{base.bl_label} (Slide)", "edit": edit, "bl_options": _Slide.bl_options})


AESTHETIC_OT_succession_slide = _slide_class(edit_ops.AESTHETIC_OT_succession, "succession")
AESTHETIC_OT_amplitude_slide = _slide_class(edit_ops.AESTHETIC_OT_amplitude, "amplitude")
AESTHETIC_OT_extent_slide = _slide_class(edit_ops.AESTHETIC_OT_extent, "extent")
AESTHETIC_OT_tension_slide = _slide_class(edit_ops.AESTHETIC_OT_tension, "tension")

SLIDES = (AESTHETIC_OT_succession_slide, AESTHETIC_OT_amplitude_slide, AESTHETIC_OT_extent_slide,
          AESTHETIC_OT_tension_slide)


class AESTHETIC_MT_slide(bpy.types.Menu):
    """The four live sliders: in the Graph Editor's and Dope Sheet's Key menus, Pose > Animation, and the hotkey"""

    bl_idname = "AESTHETIC_MT_slide"
    bl_label = "Aesthetic Edits"

    def draw(self, context):
        layout = self.layout
        layout.operator_context = 'INVOKE_DEFAULT'
        for cls, icon in zip(SLIDES, ('FORWARD', 'FULLSCREEN_ENTER', 'ARROW_LEFTRIGHT', 'FORCE_HARMONIC')):
            layout.operator(cls.bl_idname, text=cls.bl_label.replace(" (Slide)", ""), icon=icon)


def _menu_entry(self, context):
    self.layout.separator()
    self.layout.menu(AESTHETIC_MT_slide.bl_idname, icon='MOD_ARMATURE')


MENUS = ("GRAPH_MT_key", "DOPESHEET_MT_key", "VIEW3D_MT_object_animation")

classes = SLIDES + (AESTHETIC_MT_slide,)


def register_menus() -> None:
    for name in MENUS:
        getattr(bpy.types, name).append(_menu_entry)


def unregister_menus() -> None:
    for name in MENUS:
        getattr(bpy.types, name).remove(_menu_entry)
