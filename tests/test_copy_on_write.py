# SPDX-License-Identifier: GPL-3.0-or-later
"""Copy on write (issue 9, memory): a track's key arrays are the read-only keys as read until an edit changes one,
so reading an action keeps no second copy of its keys, and nothing can change the kept original in place."""

from __future__ import annotations

import numpy as np
import pytest

from aesthetic_edits import Script, Target, UnderlyingRepresentation, apply_edits, build_action, edit_types
from aesthetic_edits.properties import EditReport, MovementProperty, Parameter, writes_in_place
from aesthetic_edits.tracks import Track, freeze, frozen
from engine_fixtures import humanoid, make_track, quat_keys


def _track() -> Track:
    return make_track(0, "upper_arm.L", "rotation_quaternion", [1.0, 11.0, 21.0, 31.0], quat_keys([0, 40, -30, 0]))


def test_a_new_track_shares_its_keys_with_its_original_and_they_cannot_be_changed_in_place():
    track = _track()
    for name, kept in zip(Track._FIELDS, track._original):
        assert getattr(track, name) is kept, name
        assert not kept.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        track.values[1, 0] = 0.5
    assert not track.keys_changed()


def test_writable_copies_only_what_is_still_the_original_and_the_original_stays_as_read():
    track = _track()
    before = track._original[1].copy()
    track.writable("values")
    assert track.values is not track._original[1] and track.values.flags.writeable
    assert track.handle_left is track._original[2]  # not asked for: still shared
    own = track.values
    track.writable("values")
    assert track.values is own  # already its own: no second copy
    track.values[1, 0] = 0.5
    np.testing.assert_array_equal(track._original[1], before)
    assert track.changed_fields() == {"values"}
    np.testing.assert_array_equal(track.original().values, before)


def _given(values: np.ndarray) -> Track:
    n = len(values)
    t = np.arange(n) * 10.0 + 1.0
    hl = np.stack([np.repeat(t[:, None] - 3.0, 3, 1), values], -1)
    return Track(make_track(0, "b", "rotation_euler", t, np.zeros((n, 3))).dof, t, values, hl, hl + [6.0, 0.0],
                 *(np.zeros((n, 3), np.int32) for _ in range(4)))


def test_arrays_given_to_a_track_are_copied_unless_nothing_can_write_to_them():
    """The kept original can be changed through no array the caller holds: a view taken before, the writable base
    of a read-only view, or the given array itself."""
    keys = np.zeros((4, 3))
    keys[1] = (0.5, 0.0, 0.2)
    row = keys[1]  # a view taken before the track is made
    track = _given(keys)
    row[0] = 9.0
    keys[2, 1] = 4.0
    assert keys.flags.writeable  # the caller's array stays the caller's
    np.testing.assert_array_equal(track._original[1][1], (0.5, 0.0, 0.2))
    np.testing.assert_array_equal(track._original[1][2], 0.0)
    base = np.zeros((4, 3))
    view = base.view()
    view.flags.writeable = False  # read-only, but its base is not
    track = _given(view)
    base[1, 0] = 9.0
    assert track.values[1, 0] == 0.0 and track.values is not view
    shared = freeze(np.ones((4, 3)))[0]  # read-only all the way down: shared, not copied
    assert frozen(shared) and _given(shared).values is shared
    assert not frozen(np.ones(3)) and not frozen(view)


def test_the_original_of_a_track_shares_the_keys_as_read():
    track = _track()
    again = track.original()
    assert all(a is b for a, b in zip(again._original, track._original))
    again.writable("values")
    again.values[1, 0] = 0.25
    assert track._original[1][1, 0] != 0.25


def test_built_in_edits_leave_the_keys_they_do_not_change_shared_and_the_original_untouched():
    sk = humanoid()
    tracks = [make_track(i, bone, "rotation_quaternion", [1.0, 11.0, 21.0], quat_keys([0, 30 + 5 * i, 0]))
              for i, bone in enumerate(["upper_arm.L", "forearm.L", "spine"])]
    tracks.append(make_track(3, "hips", "location", [1.0, 11.0, 21.0], np.zeros((3, 3))))
    kept = [tuple(a.copy() for a in t._original) for t in tracks]
    action = build_action("a", UnderlyingRepresentation(sk, tracks, 24.0))
    for name, values in (("amplitude", dict(factor=1.4)), ("succession", dict(offset=0.1)),
                         ("extent", dict(method="SHOULDER", factor=0.6)), ("tension", dict(value=0.7))):
        apply_edits(Script([action]), [(edit_types()[name](**values), Target())])
    assert any(t.keys_changed() for t in tracks)
    for t, before in zip(tracks, kept):
        for name, a, b in zip(Track._FIELDS, t._original, before):
            np.testing.assert_array_equal(a, b, err_msg=f"{t.dof.name}.{name}: the original changed")
    loc = tracks[3]  # amplitude scales rotations only here; the others leave a still location alone
    assert loc.values is loc._original[1]


class _InPlace(MovementProperty):
    """An edit written the simple way (in-place writes, no `writable`): it still works."""

    name = "in_place_test"
    parameters = (Parameter("amount", 0.0, neutral=0.0), Parameter("lift", 0.0))

    def apply(self, script, target):
        report = EditReport(self.name)
        for action in script.actions:
            for track in action.tracks:
                track.values[-1] += self["amount"] + self["lift"]
                report.tracks_changed += 1
        return report


class _Soften:  # a mixin: its apply is not in the edit's own class body
    def apply(self, script, target):
        for action in script.actions:
            for track in action.tracks:
                track.values[-1] *= 1.0 - self["amount"]
        return EditReport(self.name, 1)


class _Mixed(_Soften, MovementProperty):
    name = "mixed_test"
    parameters = (Parameter("amount", 0.0, neutral=0.0),)


class _Late(MovementProperty):
    name = "late_test"
    parameters = (Parameter("amount", 0.0, neutral=0.0),)


_Late.apply = _Soften.apply  # set after the class statement


class _Subclassed(edit_types()["amplitude"]):
    """A built-in edit extended with its own in-place step after the built-in's (no copy_on_write of its own)."""

    def apply(self, script, target):
        report = super().apply(script, target)
        for action in script.actions:
            action.tracks[0].values[-1] *= 0.5
        return report


def _one_track_action():
    track = _track()
    return track, build_action("a", UnderlyingRepresentation(humanoid(), [track], 24.0))


@pytest.mark.parametrize("make", [lambda: _InPlace(amount=0.25), lambda: _InPlace(lift=0.25),
                                  lambda: _Mixed(amount=0.5), lambda: _Late(amount=0.5),
                                  lambda: _Subclassed(factor=1.2)],
                         ids=["in place", "neutral by its declared parameters, still changing", "mixin", "set later",
                              "subclass of a built-in"])
def test_edits_that_write_in_place_get_writable_tracks_however_their_apply_comes_in(make):
    edit = make()
    track, action = _one_track_action()
    before = track._original[1].copy()
    apply_edits(Script([action]), [(edit, Target())])
    assert "values" in track.changed_fields()
    np.testing.assert_array_equal(track._original[1], before)
    direct, action = _one_track_action()
    if isinstance(edit, (_InPlace, _Subclassed)):  # its apply is in its class body: a direct call works too
        edit.apply(Script([action]), Target())
        np.testing.assert_array_equal(direct.values, track.values)


def test_built_in_edits_copy_only_what_they_change():
    for name in ("amplitude", "succession", "extent", "tension"):
        assert not writes_in_place(edit_types()[name]())
    track, action = _one_track_action()
    apply_edits(Script([action]), [(_InPlace(), Target())])  # neutral: nothing changes, whatever is copied
    assert not track.keys_changed()
