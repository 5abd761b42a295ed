# SPDX-License-Identifier: GPL-3.0-or-later
"""The README's script examples run as they are, copied and pasted, on the demo's character and actions."""

from __future__ import annotations

import contextlib
import io
import re

import pytest

import rigs


def script_examples() -> list[str]:
    """The python blocks of the README's "From scripts and batch jobs" section, in order."""
    text = (rigs.REPO_ROOT / "README.md").read_text(encoding="utf-8")
    start = text.index("### From scripts and batch jobs")
    end = text.index("\n## ", start)
    blocks = re.findall(r"```python\n(.*?)```", text[start:end], flags=re.S)
    assert len(blocks) >= 2, "the README lost its script examples"
    return blocks


def demo_scene(bpy):
    """What `make demo` saves: the character `Aesthete` with the Bow, Twist and Twitch actions."""
    from demo import character

    obj = character.build_default_character("Aesthete")
    for make in (character.make_bow, character.make_twist, character.make_twitch):
        make(obj).use_fake_user = True
    return obj


def test_readme_script_examples_run_on_the_demo_scene(ext, scene, blender):
    import blendutil as bu

    obj = demo_scene(blender)
    before = {a.name: bu.snapshot(a) for a in blender.data.actions}
    out = io.StringIO()
    namespace: dict = {}
    with contextlib.redirect_stdout(out):
        for block in script_examples():
            exec(compile(block, "README.md", "exec"), namespace)  # noqa: S102 - the README's own examples
    edited = [name for name, snap in before.items()
              if name in blender.data.actions and bu.differences(snap, bu.snapshot(blender.data.actions[name]))]
    assert edited == ["Twist"], f"the examples should edit the Twist action: {edited}"
    printed = out.getvalue()
    assert "twitch:" in printed and "nothing to change" not in printed, printed
    assert obj.animation_data.action.name == "Twist"


def test_readme_examples_do_not_depend_on_one_action_name(ext, scene, blender):
    """The second example edits whatever the rig plays: here Twitch, which it was written for, and Bow."""
    obj = demo_scene(blender)
    second = script_examples()[1]
    for name in ("Twitch", "Bow"):
        action = blender.data.actions[name]
        obj.animation_data.action = action
        obj.animation_data.action_slot = action.slots[0]
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            exec(compile(second, "README.md", "exec"), {})  # noqa: S102
        assert "channel(s) edited" in out.getvalue(), out.getvalue()
