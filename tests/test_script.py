# SPDX-License-Identifier: GPL-3.0-or-later
"""The edit script / preset format (aesthetic_edits/script.py) without Blender: TOML and JSON round trips, the
smallest script, presets of release 0.1.0, and errors that name the script, the key path and what was expected for
every kind of bad script."""

from __future__ import annotations

import json

import pytest

from aesthetic_edits import script

VOCAB = {"amplitude": {"factor": script.Property("FLOAT", 0.0, 10.0), "reference": script.Property("STRING"),
                       "channels": script.Property("ENUM", items=("ROTATION", "ROTATION_LOCATION", "ALL")),
                       "ramp": script.Property("ENUM", items=("NONE", "POSE")), "target": script.Property("STRING"),
                       "only_selected": script.Property("BOOLEAN")},
         "succession": {"offset": script.Property("FLOAT", -2.0, 2.0), "target": script.Property("STRING")}}
SIM = {"rate": script.Property("INT", 100, 10000), "root_mode": script.Property("ENUM", items=("PINNED", "STANDING")),
       "mjcf_path": script.Property("STRING")}


def parse(text, **kw):
    return script.parse(text, VOCAB, "style.toml", SIM, **kw)


def test_the_smallest_script():
    s = parse('version = 1\n[[edit]]\ntype = "amplitude"\nfactor = 1.4\n')
    assert [(e.edit, e.properties, e.bones, e.enabled, e.target) for e in s.entries] == [
        ("amplitude", {"factor": 1.4}, None, True, "")]
    assert s.armatures is None and s.actions is None and s.frames is None and s.simulate is None


def test_a_full_script_round_trips_through_toml_and_json():
    entries = [script.ScriptEntry("amplitude", "0_1", ["spine", "hips"], False, {"factor": 1.5, "ramp": "POSE"},
                                  ["Arms (FK)"], (10.0, 40.0)),
               script.ScriptEntry("succession", "", None, True, {"offset": -0.25})]
    full = script.EditScript(entries, ["Rig ä"], ["Walk"], (1.0, 120.0), {"rate": 500, "root_mode": "STANDING"},
                             "shy \"style\"")
    for text, toml in ((script.dumps_toml(full), True), (script.dumps(full), False)):
        back = parse(text, toml=toml)
        assert back.as_dict() == full.as_dict()
    assert script.dumps_toml(full).startswith("version = 1\n")


def test_a_preset_of_release_0_1_is_read():
    old = json.dumps({"format": "aesthetic-edits-script", "version": 1, "edits": [
        {"edit": "amplitude", "target": "0", "bones": ["spine"], "enabled": False,
         "properties": {"factor": 2.0, "include_location": True}}]})
    (e,) = script.loads(old, VOCAB)
    assert (e.edit, e.target, e.bones, e.enabled) == ("amplitude", "0", ["spine"], False)
    assert e.properties == {"factor": 2.0, "channels": "ROTATION_LOCATION"}


V = "version = 1\n"
E = V + '[[edit]]\ntype = "amplitude"\n'


@pytest.mark.parametrize("bad, message", [
    ("version = [", "style.toml: not an edit script: the TOML cannot be read"),
    ("{not json", "style.toml: not an edit script: the JSON cannot be read"),
    ('[[edit]]\ntype = "amplitude"\n', "style.toml: not an edit script: it needs version = 1"),
    ("version = 2\n[[edit]]\ntype='amplitude'\n", "style.toml: version: edit script version 2 is not supported"),
    ('version = "1"\n', "style.toml: version: expected a whole number, got '1'"),
    (V, "style.toml: edit: the script has no [[edit]] tables and no [simulate] table"),
    (V + "colour = 'red'\n", "style.toml: colour: unknown key (a script has version, description"),
    (V + "edit = 3\n", "style.toml: edit: expected an array of [[edit]] tables"),
    (V + "[[edit]]\nfactor = 2\n", "style.toml: edit[1].type: missing"),
    (V + "[[edit]]\ntype = 'twist'\n", "style.toml: edit[1].type: unknown edit 'twist' (expected one of amplitude, "
                                       "succession)"),
    (E + "size = 2\n", "style.toml: edit[1].size: unknown key (expected one of channels, factor"),
    (E + "factor = 11\n", "style.toml: edit[1].factor: expected a number between 0 and 10, got 11"),
    (E + "factor = 'big'\n", "style.toml: edit[1].factor: expected a number, got 'big'"),
    (E + "factor = nan\n", "style.toml: edit[1].factor: expected a finite number"),
    (E + "factor = inf\n", "style.toml: edit[1].factor: expected a finite number"),
    (E + "factor = true\n", "style.toml: edit[1].factor: expected a number, got True"),
    (E + "ramp = 'WAVE'\n", "style.toml: edit[1].ramp: expected one of NONE, POSE, got 'WAVE'"),
    (E + "only_selected = 1\n", "style.toml: edit[1].only_selected: expected true or false, got 1"),
    (E + "bones = 'spine'\n", "style.toml: edit[1].bones: expected a list of names (text), got 'spine'"),
    (E + "bones = ['']\n", "style.toml: edit[1].bones: expected a list of names"),
    (E + "bone_collections = [1]\n", "style.toml: edit[1].bone_collections: expected a list of names"),
    (E + "frames = [10]\n", "style.toml: edit[1].frames: expected [first, last] frame numbers, got [10]"),
    (E + "frames = [40, 10]\n", "style.toml: edit[1].frames: the first frame (40) comes after the last (10)"),
    (E + "enabled = 'yes'\n", "style.toml: edit[1].enabled: expected true or false, got 'yes'"),
    (E + "[[edit]]\ntype = 'succession'\noffset = -3\n", "style.toml: edit[2].offset: expected a number between -2"),
    (V + "armatures = 'Rig'\n" + E[len(V):], "style.toml: armatures: expected a list of names (text), got 'Rig'"),
    (V + "frames = [1, 'x']\n" + E[len(V):], "style.toml: frames: expected [first, last] frame numbers"),
    (V + "description = 3\n" + E[len(V):], "style.toml: description: expected text, got 3"),
    (V + "[simulate]\nrate = 50\n", "style.toml: simulate.rate: expected a number between 100 and 10000, got 50"),
    (V + "[simulate]\nrate = 500.5\n", "style.toml: simulate.rate: expected a whole number, got 500.5"),
    (V + "[simulate]\nroot = 'PINNED'\n", "style.toml: simulate.root: unknown key (expected one of rate, root_mode)"),
    (V + "[simulate]\nmjcf_path = '/tmp/x'\n", "style.toml: simulate.mjcf_path: not allowed in a script"),
    (V + "simulate = 3\n", "style.toml: simulate: expected a table of property names and values, got 3"),
    ('{"version": 1, "edit": [3]}', "style.toml: edit[1]: expected a table with a type, got 3"),
    ('{"version": 1, "edit": [{"type": "amplitude", "factor": 1.1, "factor": 9}]}',
     "style.toml: not an edit script: the JSON cannot be read (the key 'factor' is given twice"),
    ('{"format": "aesthetic-edits-script", "version": 1, "edits": [{"edit": "amplitude", "colour": 1}]}',
     "style.toml: edits[1].colour: unknown key"),
])
def test_bad_scripts_name_the_script_the_key_and_what_was_expected(bad, message):
    with pytest.raises(script.ScriptError) as error:
        parse(bad)
    assert str(error.value).startswith(message), str(error.value)


def test_json_that_is_not_a_table_is_refused():
    with pytest.raises(script.ScriptError, match="style.toml: not an edit script: expected a JSON object .* got list"):
        parse("[3]", toml=False)


def test_a_script_error_is_a_value_error_for_the_callers_that_catch_those():
    assert issubclass(script.ScriptError, ValueError)


def test_no_simulate_table_where_the_simulate_pass_is_unknown():
    with pytest.raises(script.ScriptError, match="simulate: the simulate pass is not available"):
        script.parse("version = 1\n[simulate]\nrate = 500\n", VOCAB, "s.toml")


def test_targets_are_kept_without_the_action_name():
    assert script.relative_target("Wave_0_1", "Wave") == "0_1" and script.relative_target("Wave", "Wave") == ""
    assert script.absolute_target("0_1", "Walk") == "Walk_0_1" and script.absolute_target("", "Walk") == ""
    assert script.absolute_target("*_*_2", "Walk") == "Walk_*_*_2"
