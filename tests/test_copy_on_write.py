# SPDX-License-Identifier: GPL-3.0-or-later
"""Copy on write (issue 9, memory): a track's key arrays are the read-only keys as read until an edit changes one,
so reading an action keeps no second copy of its keys, and nothing can change the kept original in place."""

from __future__ import annotations

import numpy as np
import pytest

from aesthetic_edits import Script, Target, UnderlyingRepresentation, apply_edits, build_action, edit_types
from aesthetic_edits.properties import EditReport, MovementProperty, Parameter
from aesthetic_edits.tracks import Track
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


def test_a_writable_view_given_to_a_track_is_copied_so_its_base_cannot_change_the_original():
    base = np.zeros((4, 2, 4))
    values = base[:, 0]  # a writable view (not contiguous): the track must not adopt it
    values[:, 0] = 1.0
    t = np.arange(4.0)
    track = Track(make_track(0, "b", "rotation_quaternion", t, np.tile([1.0, 0, 0, 0], (4, 1))).dof, t, values,
                  np.zeros((4, 4, 2)), np.zeros((4, 4, 2)), *(np.zeros((4, 4), np.int32) for _ in range(4)))
    base[:, 0, 0] = 7.0
    np.testing.assert_array_equal(track.values[:, 0], 1.0)
    np.testing.assert_array_equal(track._original[1][:, 0], 1.0)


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
    parameters = (Parameter("amount", 0.0, neutral=0.0),)

    def apply(self, script, target):
        report = EditReport(self.name)
        if self.is_neutral():
            return report
        for action in script.actions:
            for track in action.tracks:
                track.values[-1] += self["amount"]
                report.tracks_changed += 1
        return report


def test_an_edit_that_writes_in_place_gets_writable_tracks_and_a_neutral_one_copies_nothing():
    track = _track()
    action = build_action("a", UnderlyingRepresentation(humanoid(), [track], 24.0))
    apply_edits(Script([action]), [(_InPlace(amount=0.0), Target())])
    assert track.values is track._original[1]
    apply_edits(Script([action]), [(_InPlace(amount=0.25), Target())])
    np.testing.assert_array_equal(track.values[-1], track._original[1][-1] + 0.25)
    assert track.changed_fields() == {"values"}
