# SPDX-License-Identifier: GPL-3.0-or-later
"""The simulate pass's row in the sidebar: the button, or why it cannot run (MuJoCo missing, no armature...)."""

from __future__ import annotations

from ..operators import sim_ops


def draw_simulate(layout, context) -> None:
    row = layout.row()
    row.operator_context = 'INVOKE_DEFAULT'  # the modal run: progress bar, Esc cancels
    row.operator("aesthetic.simulate", icon='PHYSICS')
    missing = sim_ops.mujoco_missing()
    if missing:
        row.enabled = False
        layout.label(text=missing, icon='ERROR')
