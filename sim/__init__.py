# SPDX-License-Identifier: GPL-3.0-or-later
"""The simulate pass (paper, section 4.4): tension-driven actuators in MuJoCo, run like a final rendering pass.

numpy and mujoco only, never bpy; it never imports `operators/` (the operator turns the rig into plain arrays):
`model` builds the character with MjSpec, `masses` weighs its segments, `tension` and `control` turn tension into
servo gains with the paper's gravity compensation, `balance` is the standing mode's reactive balance controller,
`simulate` is the stepping loop, `keys` reduces a bake's keys, `evidence` measures overshoot and swing, `quat` holds
the quaternion helpers.
"""
