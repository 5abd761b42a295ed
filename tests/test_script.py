# SPDX-License-Identifier: GPL-3.0-or-later
"""The edit script / preset format (aesthetic_edits/script.py) without Blender: a round trip, and clear ValueErrors
for malformed JSON, a wrong format or version, an unknown edit or property, and out-of-range or mistyped values."""

from __future__ import annotations

import json

import pytest

from aesthetic_edits import script

VOCAB = {"amplitude": {"factor": script.Property("FLOAT", 0.0, 10.0), "reference": script.Property("STRING"),
                       "include_location": script.Property("BOOLEAN"),
                       "ramp": script.Property("ENUM", items=("NONE", "POSE"))},
         "succession": {"offset": script.Property("FLOAT", -2.0, 2.0)}}


def text(edits, **top):
    return json.dumps({"format": script.FORMAT, "version": script.VERSION, "edits": edits, **top})


def test_a_script_round_trips():
    entries = [script.ScriptEntry("amplitude", "0_1", ["spine", "hips"], False, {"factor": 1.5, "ramp": "POSE"}),
               script.ScriptEntry("succession", "", None, True, {"offset": -0.25})]
    back = script.loads(script.dumps(entries), VOCAB)
    assert [e.as_dict() for e in back] == [e.as_dict() for e in entries]


@pytest.mark.parametrize("bad, message", [
    ("{not json", "JSON cannot be read"),
    (json.dumps({"format": "other", "version": 1, "edits": []}), "not an edit script"),
    (json.dumps({"format": script.FORMAT, "version": 2, "edits": []}), "version 2 is not supported"),
    (json.dumps({"format": script.FORMAT, "version": "1", "edits": []}), "version must be a whole number"),
    (text({}), "needs \"edits\": a list"),
    (text([{"edit": "twist"}]), "edit 1: unknown edit 'twist'"),
    (text([{"edit": "amplitude", "properties": {"size": 2}}]), "unknown property 'size'"),
    (text([{"edit": "amplitude", "properties": {"factor": 11}}]), "'factor' must be between 0 and 10, not 11"),
    (text([{"edit": "amplitude", "properties": {"factor": "big"}}]), "'factor' must be a number"),
    (text([{"edit": "amplitude", "properties": {"ramp": "WAVE"}}]), "'ramp' must be one of NONE, POSE"),
    (text([{"edit": "amplitude", "properties": {"include_location": 1}}]), "must be true or false"),
    (text([{"edit": "succession", "bones": "spine"}]), "bones must be a list of bone names or null"),
    (text([{"edit": "succession", "colour": "red"}]), "unknown field 'colour'"),
])
def test_bad_scripts_are_refused_with_a_clear_message(bad, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        script.loads(bad, VOCAB)


def test_nan_is_refused():
    with pytest.raises(ValueError, match="finite"):
        script.loads(text([{"edit": "amplitude", "properties": {"factor": float("nan")}}]), VOCAB)


def test_targets_are_kept_without_the_action_name():
    assert script.relative_target("Wave_0_1", "Wave") == "0_1" and script.relative_target("Wave", "Wave") == ""
    assert script.absolute_target("0_1", "Walk") == "Walk_0_1" and script.absolute_target("", "Walk") == ""
    assert script.absolute_target("*_*_2", "Walk") == "Walk_*_*_2"
