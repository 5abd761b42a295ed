"""The contacts' joint rate (aesthetic_edits/edits/_joint_rate.py), in numpy: holding a planted foot never turns a
joint from one frame to the next more than the original or the edit does there plus JOINT_RATE (issue 8: blend-in
without joint pops). A one-frame jolt of the hips (a capture glitch a succession delays) used to counter-turn the
held foot by the whole jolt; a nearly straight knee used to snap straight for a rise of the hips of 0.4% of the
leg's length."""

from __future__ import annotations

import numpy as np

from aesthetic_edits import rotations as rot
from aesthetic_edits.edits import Contacts
from aesthetic_edits.edits._joint_rate import JOINT_RATE, rate_limited, turns
from aesthetic_edits.hierarchy import Target
from aesthetic_edits.kinematics import pose_matrices
from aesthetic_edits.representation import Script, UnderlyingRepresentation, build_action
from aesthetic_edits.skeleton import Skeleton
from engine_fixtures import bone_matrix, make_track, quat_keys

FRAMES = np.arange(0.0, 31.0)
LEG = [("hips", None, (0, 0, 1.0), (0, 0, 1.1)), ("thigh.L", "hips", (0.1, 0, 1.0), (0.1, 0, 0.55)),
       ("shin.L", "thigh.L", (0.1, 0, 0.55), (0.1, 0, 0.1)), ("foot.L", "shin.L", (0.1, 0, 0.1), (0.1, -0.15, 0.05))]


def standing_leg(edit):
    """A leg standing still with the knee bent 12 degrees, its foot pinned over the whole take, and `edit(tracks)`
    changing the keys afterwards (as an earlier edit would): the action, and the tracks by bone and channel."""
    names = [b[0] for b in LEG]
    sk = Skeleton(names, np.array([names.index(b[1]) if b[1] else -1 for b in LEG]),
                  np.stack([bone_matrix(b[2], b[3]) for b in LEG]),
                  np.array([np.linalg.norm(np.subtract(b[3], b[2])) for b in LEG]))
    n = len(FRAMES)
    bends = {"hips": 0.0, "thigh.L": 6.0, "shin.L": -12.0, "foot.L": 6.0}
    tracks = [make_track(i, bone, "rotation_quaternion", FRAMES, quat_keys(np.full(n, angle)))
              for i, (bone, angle) in enumerate(bends.items())]
    tracks.append(make_track(len(tracks), "hips", "location", FRAMES, np.zeros((n, 3))))
    rep = UnderlyingRepresentation(sk, tracks, 24.0)
    action = build_action("Act", rep, loop="OFF")
    by = {(t.dof.bone, t.dof.channel): t for t in tracks}
    edit(by)
    for t in tracks:  # flat handles on the edited values, as make_track gives
        t.writable("handle_left", "handle_right")
        t.handle_left[..., 1] = t.values
        t.handle_right[..., 1] = t.values
    return action, rep, by


def hold(action):
    Contacts(feet=False, user={"foot.L": [[0, 30]]}, lower_hips=False).apply(Script([action]), Target())


def foot_pose(rep):
    return pose_matrices(rep, ["foot.L"], FRAMES)["foot.L"]


def local_turns(track):
    return np.degrees(turns(rot.quat_normalize(track.values)))


def test_a_jolt_of_the_hips_does_not_counter_turn_the_held_foot():
    def jolt(by):  # the hips twist 15 degrees for frames 10 and 11 only
        angles = np.where((FRAMES >= 10) & (FRAMES <= 11), 15.0, 0.0)
        by["hips", "rotation_quaternion"].writable().values[:] = quat_keys(angles, (0, 1, 0))

    action, rep, by = standing_leg(jolt)
    planted = foot_pose(UnderlyingRepresentation(rep.skeleton, [t.original() for t in rep.tracks], rep.fps))
    hold(action)
    after = foot_pose(rep)
    foot = local_turns(by["foot.L", "rotation_quaternion"])
    assert foot.max() <= np.degrees(JOINT_RATE) + 1e-6, foot  # it turned 15.1 degrees into the jolt and out
    assert np.abs(after[:, :3, 3] - planted[:, :3, 3]).max() < 1e-6  # the foot itself stays where it stood
    turned = np.degrees(np.arccos(np.clip((np.trace(np.einsum("fji,fjk->fik", after[:, :3, :3], planted[:, :3, :3]),
                                                     axis1=1, axis2=2) - 1) / 2, -1, 1)))
    assert 0 < turned.max() < 15.0 and turned[20:].max() < 1e-4  # it gives way for a few frames, then is back


def test_a_nearly_straight_knee_does_not_snap_straight():
    def rise(by):  # the hips rise 4 mm (0.4% of the leg) for frames 10 to 12
        by["hips", "location"].writable().values[(FRAMES >= 10) & (FRAMES <= 12), 1] = 0.004  # +Y along the hips: up

    action, rep, by = standing_leg(rise)
    planted = foot_pose(UnderlyingRepresentation(rep.skeleton, [t.original() for t in rep.tracks], rep.fps))
    hold(action)
    knee = local_turns(by["shin.L", "rotation_quaternion"])
    assert knee.max() <= np.degrees(JOINT_RATE) + 1e-6, knee  # the solve alone turned it 6.8 degrees in a frame
    miss = np.linalg.norm(foot_pose(rep)[:, :3, 3] - planted[:, :3, 3], axis=1)
    assert miss.max() < 0.003 and miss[16:].max() < 1e-6  # at most 3 mm short of the plant, then on it again


def test_the_limit_keeps_fixed_keys_and_changes_nothing_within_the_budget():
    q = quat_keys([0, 0, 0, 20, 0, 0, 0])  # a 20 degree spike held at key 3, between keys held at 0
    fixed = np.array([True, False, False, True, False, False, True])
    out = rate_limited(q, fixed, np.full(6, np.radians(8.0)))
    np.testing.assert_allclose(out, quat_keys([0, 4, 12, 20, 12, 4, 0]), atol=1e-12)  # forward, then backward
    calm = quat_keys([0, 1, 2, 3])
    assert rate_limited(calm, np.zeros(4, bool), np.full(3, np.radians(5.0))) is calm
