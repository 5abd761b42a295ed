# SPDX-License-Identifier: GPL-3.0-or-later
"""The simulate pass (paper, section 4.4): tension-driven actuators in MuJoCo, run like a final rendering pass.

This release holds how a transition's tension becomes actuator gains; building the MuJoCo character, gravity
compensation, balance and baking the result back are the next milestone.
"""
