# SPDX-License-Identifier: GPL-3.0-or-later
"""The Aesthetic Edits engine: the underlying motion representation and the movement-property edits.

Pure numpy: no bpy, no mathutils, so the maths is tested in milliseconds without Blender. Blender's F-curves are
mapped in and out by `operators/fcurve_adapter.py`.
"""

from .hierarchy import Action, Cycle, Pose, Target, TransitionElement
from .properties import MovementProperty, Parameter, Ramp, apply_edits, edit_types, register_edit
from .representation import Script, UnderlyingRepresentation, build_action
from .skeleton import Skeleton
from .tracks import Dof, Track

from . import edits  # noqa: E402,F401  (registers the built-in edits)

__all__ = ["Action", "Cycle", "Dof", "MovementProperty", "Parameter", "Pose", "Ramp", "Script", "Skeleton",
           "Target", "Track", "TransitionElement", "UnderlyingRepresentation", "apply_edits", "build_action",
           "edit_types", "register_edit"]
