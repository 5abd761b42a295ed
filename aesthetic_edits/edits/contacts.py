# SPDX-License-Identifier: GPL-3.0-or-later
"""Contacts: planted feet (and hands the user pins) keep where the unedited motion had them, through every edit.

The paper leaves end-effector constraints to future work; this movement property runs after every other edit
(stage 90). It compares the edited tracks with the tracks as they were read (`Track.unedited()`): during each
contact the end effector follows its original world position and orientation, frame by frame. The limb's two bones
are solved with two-bone IK in the limb's own swivel plane, then the end bone's local rotation restores its world
orientation (and a toe its original local rotation). Outside a contact the solve eases out over `blend` frames, so
the edit itself takes over without a pop. When a leg cannot reach, the hips (the root's location) come down just
enough, eased in and out the same way. Rigify IK controls (`foot_ik.L`) are moved instead of FK bones.

No joint pops (`_joint_rate`): the solve never turns a joint from one key to the next more than the original or the
edit turns it there plus 3 degrees per frame. The knee's solved bend is limited like a soft IK (near full stretch
a tiny change of reach straightens the knee fast; the ankle then stops a hair short on the line to its goal), and
every solved local rotation is limited with the thigh's and shin's contact keys fixed, so the eases take the limit
there, while a held foot's orientation gives way for the few frames where keeping it would counter-turn the ankle
against a jolt of the hips (a capture glitch that a succession delays into the hips' frames).

Only limbs whose contacts the edits disturbed are touched, so a neutral edit, or one on the arms only, leaves the
legs bit-identical. Keys are moved where they are: on keyed motion the contact holds at the keys inside it, and
Blender's interpolation between keys follows (not guaranteed between keys).
"""

from __future__ import annotations

import numpy as np

from .. import memo
from .. import rotations as rot
from ..contacts import (Contact, IkControl, LimbChain, detect_foot_contacts, find_ik_controls, find_leg_chains, fk,
                        fk_remembered, foot_signals, parse_user_contacts, sample_frames, weights)
from ..hierarchy import Target
from ..kinematics import pose_matrices, relative_rest, rotation
from ..limbs import find_arm_chains
from ..skeleton import side_of
from ..properties import EditReport, MovementProperty, Parameter
from ..representation import Script, UnderlyingRepresentation
from ..tracks import Track
from . import _joint_rate
from ._common import rotations_into

MAX_BLEND_SECONDS = 1.0  # the longest ease in or out of a contact
EASE_RATE = np.radians(2.0)  # the most an ease adds to a joint's turn per frame, where there is room for it
REACH = 1.0 - 1e-3  # a leg is solved to at most this fraction of full stretch (a locked knee cannot turn)
_SAME = 1e-7  # relative to the limb's length, and radians: below this an edit did not disturb a contact


class Contacts(MovementProperty):
    name = "contacts"
    copy_on_write = True  # its in-place writes go through Track.writable
    stage = 90  # after every other edit
    description = "Keep planted feet (and user-set contacts) where the unedited motion had them"
    parameters = (
        Parameter("feet", True, description="Find foot contacts automatically (low and slow)"),
        Parameter("user", None, description="Contacts set by the user: {bone: [[first, last frame], ...]}"),
        Parameter("blend", 4.0, minimum=0.0, maximum=100.0, description="Frames to ease in and out of a contact"),
        Parameter("lower_hips", True, description="Lower the hips where a leg cannot reach its contact"),
    )

    def apply(self, script: Script, target: Target) -> EditReport:
        report = EditReport(self.name)
        for action in script.actions:
            rep = action.representation
            if not any(t.keys_changed() for t in rep.tracks):
                continue  # nothing was edited, so nothing can have been disturbed
            if self["feet"] and not self["user"] and _legs_untouched(rep):
                continue  # (an edit of the arms only: the feet cannot have moved)
            original = _unedited(rep)
            moved = _keep(rep, original, self, report)
            _close_seams(action, moved)
            report.tracks_changed += len(moved)
            if target.bones is not None:
                outside = sorted({b for b in moved if b not in target.bones})
                if outside:
                    report.notes.append("contacts moved bones outside the selection: " + ", ".join(outside))
        return report


def _close_seams(action, moved: set[str]) -> None:
    """On a loop, a joint joined at the seam must still start and end alike: the contacts at its two ends are eased
    separately and can solve its first and last keys a hair apart, so the last key takes the first one's pose."""
    if getattr(action, "loop", None) is None:
        return
    for track in action.tracks:
        if not track.seam or track.dof.bone not in moved or len(track.times) < 2:
            continue
        if np.array_equal(track.values[0], track.values[-1]):
            continue
        delta = track.values[0] - track.values[-1]
        track.writable("values", "handle_left", "handle_right")
        track.values[-1] = track.values[0]
        track.handle_left[-1, :, 1] += delta
        track.handle_right[-1, :, 1] += delta


_LEGGY = ("leg", "thigh", "shin", "knee", "foot", "ankle", "calf", "toe")


def chains_and_contacts(rep: UnderlyingRepresentation, original: UnderlyingRepresentation, feet: bool,
                        user: dict | None, report: EditReport | None = None):
    """The limbs to hold and their contacts: [(LimbChain or IkControl, [Contact, ...])]."""
    sk = rep.skeleton
    animated = set(rep.animated_bones())
    all_legs = find_leg_chains(sk)
    legs = [c for c in all_legs if rep.rotation_track(c.upper) and rep.rotation_track(c.lower)]
    controls = [c for c in find_ik_controls(sk, animated) if _ik_tracks(rep, c.bone)]
    arms = [LimbChain(a.side, a.upper, a.fore, a.hand, kind="arm") for a in find_arm_chains(sk)
            if a.hand and rep.rotation_track(a.upper) and rep.rotation_track(a.fore)]
    out: list = []
    found: list[Contact] = []
    missing = sorted({"L", "R"} - {c.side for c in legs + controls})
    if feet and report is not None and missing and any(
            side_of(n) in missing and any(w in n.lower() for w in _LEGGY) for n in animated):
        # Said only where a keyed bone on that side looks like part of a leg, so upper-body rigs hear nothing.
        report.notes.append(f"no keyed {' or '.join(missing)} leg found to keep its foot planted (looked for "
                            "thigh > shin > foot bones named like UpperLeg/UpLeg/Thigh, LowerLeg/Leg/Shin/Knee, "
                            "Foot/Ankle, or a keyed foot_ik control); name-prefixed bones are read without their "
                            "prefix")
    if feet:
        ik_sides = {c.side for c in controls}
        fk_legs = [c for c in legs if c.side not in ik_sides]
        if fk_legs:
            found += detect_foot_contacts(original, fk_legs)
        if controls:
            found += _ik_contacts(original, controls, all_legs)
    set_by_user = parse_user_contacts(user)
    limbs = [c for c in controls] + [c for c in legs if c.side not in {k.side for k in controls}] + arms
    for contact in set_by_user:
        if not any(_effector(limb) == contact.bone or getattr(limb, "toe", None) == contact.bone for limb in limbs):
            if report is not None:
                report.notes.append(f"no limb ends at '{contact.bone}': its contact was left out")
    for limb in limbs:
        mine = [c for c in found + set_by_user if c.bone in (_effector(limb), getattr(limb, "toe", None))]
        if mine:
            out.append((limb, mine))
    return out


def _effector(limb) -> str:
    return limb.bone if isinstance(limb, IkControl) else limb.end


def _ik_tracks(rep: UnderlyingRepresentation, bone: str):
    loc = rep.track_for(bone, "location")
    r = rep.rotation_track(bone)
    if loc is None or loc.dof.components != (0, 1, 2):
        return None
    return loc, r


def _ik_contacts(original: UnderlyingRepresentation, controls: list[IkControl], legs: list[LimbChain]):
    """Contacts of IK-keyed feet, found on the controls themselves (the FK bones do not move); the body is carried
    by Rigify's `torso` control where there is one."""
    sk = original.skeleton
    by_side = {leg.side: leg for leg in legs}
    stand_ins, hips = [], {}
    animated = set(original.animated_bones())
    for c in controls:
        leg = by_side.get(c.side)
        if leg is None:
            continue
        stand_ins.append(LimbChain(c.side, leg.upper, leg.lower, c.bone))
        if "torso" in sk and "torso" in animated:
            hips[c.bone] = "torso"
    return detect_foot_contacts(original, stand_ins, hips=hips) if stand_ins else []


# -- holding the limbs ---------------------------------------------------------------------------------------
def _content(rep: UnderlyingRepresentation) -> tuple:
    """What the unedited motion of a representation is made of (its tracks' keys as read), for the session memo's
    keys."""
    return (rep.skeleton.rest, rep.fps, tuple((t.dof.data_path, t.dof.components, t.dof.rotation_mode)
                                              + t._original[:6] for t in rep.tracks))


def _unedited(rep: UnderlyingRepresentation) -> UnderlyingRepresentation:
    """The motion as it was read, never edited: its forward kinematics are computed once per bone and frames. In a
    live edit it is built once for the whole session (the key is the unedited keys themselves), with its key arrays
    read-only so nothing can change it from one update to the next."""
    if not memo.active():  # (read-only views of the keys as read: no copy of the whole motion)
        original = UnderlyingRepresentation(rep.skeleton, [t.unedited() for t in rep.tracks], rep.fps, rep.limits)
        original._memo_key, original._fk_cache = None, {}
        return original
    # Each update's tracks are copies sharing the keys as read (and their dofs): found again by identity, the
    # objects themselves kept alongside so no id is reused while the session lasts.
    seen = memo.shelf("unedited, by identity")
    ident = (id(rep.skeleton), id(rep.limits), rep.fps,
             tuple((id(t.dof), id(t._original), t.dense, t.resampled, t.unread) for t in rep.tracks))
    hit = seen.get(ident)
    if hit is not None and hit[0] is rep.skeleton and hit[1] is rep.limits and all(
            dof is t.dof and keys is t._original for (dof, keys), t in zip(hit[2], rep.tracks)):
        return hit[3]
    key = memo.digest(*_content(rep), rep.skeleton.names, rep.skeleton.parents, repr(rep.limits),
                      tuple((t.dense, t.resampled, tuple(sorted(t.unread))) for t in rep.tracks))
    kept = memo.shelf("unedited", key)
    if "rep" not in kept:
        tracks = [t.unedited() for t in rep.tracks]  # (their key arrays are the read-only keys as read)
        original = UnderlyingRepresentation(rep.skeleton, tracks, rep.fps, rep.limits)
        original._memo_key, original._fk_cache = key, memo.shelf("unedited fk", key)
        kept["rep"] = original
    seen[ident] = (rep.skeleton, rep.limits, [(t.dof, t._original) for t in rep.tracks], kept["rep"])
    return kept["rep"]


def _found(rep, original, feet: bool, user) -> tuple[list, list[str]]:
    """The limbs and contacts (found on the unedited motion) with what to tell the user about them."""
    report = EditReport("contacts")
    limbs = chains_and_contacts(rep, original, feet, user, report)
    return limbs, report.notes


def _keep(rep, original, edit: Contacts, report: EditReport) -> set[str]:
    feet, user = bool(edit["feet"]), edit["user"]
    if memo.active():
        limbs, notes = memo.cached("contacts found", lambda: _found(rep, original, feet, user),
                                   original._memo_key, feet, repr(user))
    else:
        limbs, notes = _found(rep, original, feet, user)
    report.notes.extend(notes)
    blend = float(edit["blend"])
    moved: set[str] = set()
    # The edited pose's forward kinematics, shared by the checks and the hips until the first key is written.
    before: dict = {}
    disturbed = [(limb, cs) for limb, cs in limbs if _disturbed(rep, original, limb, cs, before)]
    if not disturbed:
        return moved
    legs = [(limb, cs) for limb, cs in disturbed if isinstance(limb, LimbChain) and limb.kind == "leg"]
    if legs and edit["lower_hips"]:
        moved |= _lower_hips(rep, original, legs, blend, report, before)
    # (keys are written from here on: `before` is not used again)
    disturbed = [(limb, _bridged(cs, 2 * blend)) for limb, cs in disturbed]
    for limb, cs in disturbed:
        if isinstance(limb, IkControl):
            moved |= _hold_control(rep, original, limb, cs, blend)
        else:
            moved |= _hold_chain(rep, original, limb, cs, blend, report)
    return moved


def _legs_untouched(rep) -> bool:
    """Both legs (or IK feet) are found and no track of their feet's bones, or of any bone above them, changed: then
    no contact can have been disturbed (what `_disturbed` would find for each), without finding the contacts."""
    sk = rep.skeleton
    legs = [c for c in find_leg_chains(sk) if rep.rotation_track(c.upper) and rep.rotation_track(c.lower)]
    controls = [c for c in find_ik_controls(sk, set(rep.animated_bones())) if _ik_tracks(rep, c.bone)]
    if {c.side for c in legs + controls} != {"L", "R"}:
        return False  # (the contacts pass says what it misses)
    ends = [c.bone for c in controls] + [b for c in legs for b in (c.end, c.toe) if b]
    carry = set(ends).union(*(sk.ancestors(b) for b in ends))  # the bones that move a foot
    return not any((t.dof.bone is None or t.dof.bone in carry) and t.keys_changed() for t in rep.tracks)


def _bridged(contacts: list[Contact], gap: float) -> list[Contact]:
    """A limb's contacts with the short lifts between them held through: easing out and back in within a few
    frames would snap the limb twice, so there it follows its original pose throughout."""
    out: list[Contact] = []
    for c in sorted(contacts, key=lambda c: (c.start, c.end)):
        if out and c.start - out[-1].end <= gap:
            out[-1] = Contact(out[-1].bone, out[-1].start, max(out[-1].end, c.end), out[-1].source)
        else:
            out.append(c)
    return out


def _contact_frames(rep, contacts: list[Contact]) -> np.ndarray:
    frames = [np.arange(np.ceil(c.start), np.floor(c.end) + 1) for c in contacts]
    return np.unique(np.concatenate(frames)) if frames else np.zeros(0)


def _edited_fk(rep, bones, times: np.ndarray, known: dict) -> dict[str, np.ndarray]:
    """`pose_matrices` of the edited pose, remembered in `known` per frames: only while no key of `rep` changes, so
    the caller drops `known` before the first write."""
    return fk_remembered(rep, bones, times, known)


def _disturbed(rep, original, limb, contacts, known: dict) -> bool:
    """Did the edits move the end effector anywhere during its contacts?"""
    bone = _effector(limb)
    frames = _contact_frames(rep, contacts)
    if len(frames) == 0:
        return False
    a = _edited_fk(rep, [bone], frames, known)[bone]
    b = fk(original, [bone], frames)[bone]
    size = max(float(np.ptp(rep.skeleton.rest[:, :3, 3], axis=0).max()), 1e-9)
    return bool(np.abs(a[:, :3, 3] - b[:, :3, 3]).max() > _SAME * size or np.abs(a[:, :3, :3] - b[:, :3, :3]).max()
                > _SAME)


def _goal(rep, original, bone: str, times: np.ndarray, w: np.ndarray, now: np.ndarray | None = None):
    """Where the end effector should be: its edited pose (`now`, its pose matrices at the times, if known) eased
    towards its original one by the weights."""
    now = pose_matrices(rep, [bone], times)[bone] if now is None else now
    was = fk(original, [bone], times)[bone]
    q_now = rot.matrix_to_quat(_orthonormal(now[:, :3, :3]))
    q_was = rot.quat_match_sign(_unedited_quat(original, bone, times, was), q_now)
    return _goal_position(now, was, w), rot.quat_to_matrix(rot.quat_slerp(q_now, q_was, w))


def _goal_position(now: np.ndarray, was: np.ndarray, w: np.ndarray) -> np.ndarray:
    return now[:, :3, 3] + w[:, None] * (was[:, :3, 3] - now[:, :3, 3])


def _unedited_quat(original, bone: str, times: np.ndarray, was: np.ndarray) -> np.ndarray:
    """The original orientation of a bone (`was`, its pose matrices at the times) as quaternions: found once per
    bone and frames in a live edit."""
    if getattr(original, "_memo_key", None) is None:
        return rot.matrix_to_quat(_orthonormal(was[:, :3, :3]))
    return memo.cached("unedited orientation", lambda: rot.matrix_to_quat(_orthonormal(was[:, :3, :3])),
                       original._memo_key, bone, np.asarray(times, dtype=np.float64))


_POLAR_DONE = 1e-14  # |X^T X - I| below this: X is within about half of it of its polar factor


def _orthonormal(m: np.ndarray) -> np.ndarray:
    """The nearest rotations (the polar factor U V^T of the SVD) of 3x3 matrices. The matrices here are products of
    rotations (quaternions and float32 rest matrices), orthonormal but for rounding, so Newton-Schulz steps
    X <- X (3I - X^T X) / 2 find the polar factor (quadratically: two steps from float32's error) at a fraction of
    an SVD's cost; any matrix that is not that close to one is still solved by the SVD."""
    m = np.asarray(m, dtype=np.float64)
    flat = m.reshape(-1, 3, 3)
    x = flat
    for _ in range(3):
        e = np.matmul(x.transpose(0, 2, 1), x)
        e[:, [0, 1, 2], [0, 1, 2]] -= 1.0
        err = np.abs(e).reshape(len(x), 9).max(axis=1)
        err[~np.isfinite(err)] = np.inf  # (NaN: the SVD's, as before)
        if not np.any(err > _POLAR_DONE):
            return (x.copy() if x is flat else x).reshape(m.shape)
        if np.any(err > 1e-3):
            break  # far from a rotation: the SVD
        x = x - 0.5 * np.matmul(x, e)
    e = np.matmul(x.transpose(0, 2, 1), x)
    e[:, [0, 1, 2], [0, 1, 2]] -= 1.0
    far = ~(np.abs(e).reshape(len(x), 9).max(axis=1) <= _POLAR_DONE)
    x = x.copy() if x is flat else x
    if far.any():  # (LAPACK only when needed: each call has a fixed cost, large where its threads wait for a core)
        u, _, vt = np.linalg.svd(flat[far])
        x[far] = u @ vt
    return x.reshape(m.shape)


def _lower_hips(rep, original, legs, blend: float, report: EditReport, known: dict) -> set[str]:
    """Bring the root down along "up" where a leg cannot reach its contact, eased like the contacts."""
    sk = rep.skeleton
    chains = [limb for limb, _ in legs]
    root = _root_mover(rep, chains)
    frames = sample_frames(rep, None)
    if len(frames) == 0:
        return set()
    up = _up(original, chains, frames)
    drop = np.zeros(len(frames))
    for limb, cs in legs:
        sel = weights(frames, cs, 0.0) >= 1.0
        if not sel.any():
            continue
        m = _edited_fk(rep, [limb.upper, limb.lower, limb.end], frames[sel], known)
        goal = _goal_position(m[limb.end], fk(original, [limb.end], frames[sel])[limb.end],
                              np.ones(int(sel.sum())))
        hip, knee, ankle = (m[b][:, :3, 3] for b in (limb.upper, limb.lower, limb.end))
        reach = (np.linalg.norm(knee - hip, axis=1) + np.linalg.norm(ankle - knee, axis=1)) * REACH
        r = hip - goal
        r_up = r @ up
        r_side = np.linalg.norm(r - r_up[:, None] * up, axis=1)
        need = np.where(np.linalg.norm(r, axis=1) > reach,
                        r_up - np.sqrt(np.maximum(reach ** 2 - r_side ** 2, 0.0)), 0.0)
        drop[sel] = np.maximum(drop[sel], need)
    if not np.any(drop > 1e-4 * _leg_length(sk, chains[0])):
        return set()
    if root is None:
        report.notes.append("a leg cannot reach its contact, and no animated root location can lower the hips")
        return set()
    drop = _ease(frames, drop, blend)
    track = rep.track_for(root, "location")
    t = track.times
    x = np.interp(t, frames, drop)
    parent = sk.parent(root)
    if parent is None:
        basis_rot = np.broadcast_to(sk.rest[sk.index(root), :3, :3], (len(t), 3, 3))
    else:
        pm = pose_matrices(rep, [parent], t)[parent]
        basis_rot = (pm @ relative_rest(sk.rest[sk.index(parent)], sk.rest[sk.index(root)]))[:, :3, :3]
    delta = np.einsum("nji,nj->ni", basis_rot, -x[:, None] * up)  # world offset into the location's frame
    changed = np.abs(delta).max(axis=1) > 0
    if not changed.any():
        return set()
    track.writable("values", "handle_left", "handle_right")
    track.values[changed] += delta[changed]
    track.handle_left[changed, :, 1] += delta[changed]
    track.handle_right[changed, :, 1] += delta[changed]
    share = drop.max() / max(_leg_length(sk, chains[0]), 1e-9)
    report.notes.append(f"hips lowered by up to {f'{share:.1%}' if share >= 0.0005 else 'less than 0.1%'} of a "
                        "leg's length where a leg could not reach its contact")
    return {root}


def _up(original, chains: list[LimbChain], frames: np.ndarray) -> np.ndarray:
    """The unedited motion's up axis (found once in a live edit)."""
    if getattr(original, "_memo_key", None) is None:
        return foot_signals(original, chains, frames).up
    return memo.cached("unedited up", lambda: foot_signals(original, chains, frames).up, original._memo_key,
                       tuple((c.upper, c.lower, c.end, c.toe) for c in chains), frames)


def _ease(frames: np.ndarray, x: np.ndarray, blend: float) -> np.ndarray:
    """A running maximum spread over `blend` frames each side with a smooth falloff, so corrections never pop."""
    if blend <= 0:
        return x
    out = x.copy()
    for k in range(1, int(np.ceil(blend)) + 1):
        s = 1.0 - k / (blend + 1.0)
        f = s * s * (3 - 2 * s)
        out[k:] = np.maximum(out[k:], f * x[:-k])
        out[:-k] = np.maximum(out[:-k], f * x[k:])
    return out


def _leg_length(sk, chain: LimbChain) -> float:
    return float(sk.lengths[sk.index(chain.upper)] + sk.lengths[sk.index(chain.lower)])


def _root_mover(rep, chains) -> str | None:
    """The topmost ancestor of the legs with an animated location: what lowers the hips."""
    sk = rep.skeleton
    ancestors = sk.ancestors(chains[0].upper)
    for bone in reversed(ancestors):
        track = rep.track_for(bone, "location")
        if track is not None and track.dof.components == (0, 1, 2) and all(bone in sk.ancestors(c.upper)
                                                                            for c in chains):
            return bone
    return None


def _write_rotations(track: Track, rows: np.ndarray, q: np.ndarray) -> bool:
    if len(rows) == 0:
        return False
    before = track.values[rows]
    new = rotations_into(track, rows, q)
    if np.array_equal(new, before):
        return False
    delta = new - before
    track.writable("values", "handle_left", "handle_right")
    track.values[rows] = new
    track.handle_left[rows, :, 1] += delta
    track.handle_right[rows, :, 1] += delta
    return True


def _fill_gaps(track: Track, frames: np.ndarray, tolerance: float) -> None:
    """Keys at `frames` (inside contacts) where the track has none within `tolerance`: copies of the key before,
    then set by the solve. They are not pose keys (the edit structure stays as it was)."""
    if len(track.times) < 1 or len(frames) == 0:
        return
    if frames[0] < track.times[0] - tolerance:
        # Before the first key (held by constant extrapolation): the first key moves to the contact's first frame
        # and a copy of it stays where it was.
        shift = frames[0] - track.times[0]
        first = float(track.times[0])
        track.writable("times", "handle_left", "handle_right")
        track.times[0] = frames[0]
        track.handle_left[0, :, 0] += shift
        track.handle_right[0, :, 0] += shift
        pose_keys, segments = track.pose_keys.copy(), track.segment_pose
        track.insert_keys(np.array([0]), np.array([first]))
        track.pose_keys, track.segment_pose = np.where(pose_keys > 0, pose_keys + 1, 0), segments
        track.writable("interpolation")
        track.interpolation[0] = track.interpolation[1]
    if frames[-1] > track.times[-1] + tolerance:
        # After the last key (held by constant extrapolation): a copy of the last key at the contact's last frame,
        # a pose key with a hold before it, so the track still ends on a pose key.
        track.insert_keys(np.array([len(track.times) - 1]), np.array([frames[-1]]))
    for _ in range(64):
        near = np.searchsorted(track.times, frames)
        gap = np.minimum(np.abs(track.times[np.clip(near, 0, len(track.times) - 1)] - frames),
                         np.abs(track.times[np.clip(near - 1, 0, None)] - frames))
        want = frames[gap > tolerance]
        if len(want) == 0:
            return
        after = np.searchsorted(track.times, want) - 1
        after, first = np.unique(after, return_index=True)  # one new key per key each round
        pose_keys, segments = track.pose_keys.copy(), track.segment_pose
        positions = track.insert_keys(after, want[first])
        old = np.flatnonzero(~np.isin(np.arange(len(track.times)), positions))
        track.pose_keys, track.segment_pose = old[pose_keys], segments
        track.interpolation[positions] = track.interpolation[positions - 1]


def _align_keys(tracks: list[Track], contacts) -> None:
    """Key the whole limb on the same frames inside its contacts, so it is solved as one. An earlier edit may have
    moved the joints' keys apart (a succession delays each joint by its own fraction of a frame) or opened gaps
    (its delayed start). Dense motion (a key on every frame) gets a key on every whole frame of its contacts;
    keyed motion gets each joint's keys on the other joints' key frames there, and a key on each contact's first
    and last whole frame where it has none (a succession's delayed start spreads the keys out, so the nearest key
    can fall outside the contact, eased, and the frames up to it would drift off the plant)."""
    spans = [(np.ceil(c.start - 1e-6), np.floor(c.end + 1e-6)) for c in contacts]
    whole = np.unique(np.concatenate([np.arange(a, b + 1) for a, b in spans])) if spans else np.zeros(0)
    inside = [t.times[np.any([(t.times >= a - 1e-6) & (t.times <= b + 1e-6) for a, b in spans], axis=0)]
              for t in tracks] if spans else []
    edges = [e for a, b in spans if b >= a for e in (a, b)]
    shared = np.unique(np.concatenate(inside + [np.array(edges, dtype=float)])) if inside else np.zeros(0)
    for track in tracks:
        if track.dense:
            _fill_gaps(track, whole, 0.05)
        else:
            _fill_gaps(track, shared, 1e-3)


def _hold_chain(rep, original, limb: LimbChain, contacts, blend: float, report: EditReport) -> set[str]:
    """Two-bone IK in the swivel plane onto the original end effector, then the end bone's orientation, at every
    key the contacts weigh on; in the blend frames the local rotations ease from the edit's to the solved ones
    (joint space: a nearly straight knee does not snap, as it would if the target were eased instead)."""
    tracks = {b: rep.rotation_track(b) for b in limb.bones}
    _align_keys([t for t in tracks.values() if t is not None], contacts)
    times = np.unique(np.concatenate([tracks[b].times for b in limb.bones if tracks[b] is not None]))
    longest = MAX_BLEND_SECONDS * rep.fps
    sel = weights(times, contacts, max(blend, longest)) > 0
    if not sel.any():
        return set()
    T = times[sel]
    local = {b: rotation(t, T) for b, t in tracks.items() if t is not None}  # the edit's, read once
    solved, missed = _solve_chain(rep, original, limb, T, local)
    # How far the edit is from the solve at each key: each ease is long enough to spread that gap at EASE_RATE per
    # frame (at least `blend` frames, at most MAX_BLEND_SECONDS, and never more than half the way to the limb's
    # next contact).
    gap = np.zeros(len(T))
    for bone, q in solved.items():
        track = tracks.get(bone)
        if track is None:
            continue
        gap = np.maximum(gap, 2 * np.arccos(np.clip(np.abs(np.sum(local[bone] * q, axis=1)), 0, 1)))
    W = weights(T, contacts, 0.0, _ease_lengths(T, gap, contacts, blend, longest))
    missed &= W >= 1.0
    moved = set()
    for bone, q in solved.items():
        track = tracks.get(bone)
        if track is None:
            if bone == limb.end:
                report.notes.append(f"'{bone}' has no rotation keys: its orientation was not kept")
            continue
        rows = np.flatnonzero(np.isin(track.times, T))
        at = np.searchsorted(T, track.times[rows])
        keep = W[at] > 0
        rows, at = rows[keep], at[keep]
        now = rot.quat_normalize(rot.quat_from_rotation_mode(track.values, track.dof.rotation_mode))
        q = rot.quat_slerp(now[rows], rot.quat_match_sign(q[at], now[rows]), W[at])
        # Within contacts the thigh and shin hold the foot exactly; its orientation gives way to the rate limit.
        q = _joint_rate.limit_track(track, original.rotation_track(bone), now, rows, q,
                                    W[at] >= 1.0 if bone != limb.end else np.zeros(len(rows), dtype=bool))
        if _write_rotations(track, rows, q):
            moved.add(bone)
    if missed.any():
        report.notes.append(f"{limb.end}: contact not kept at {int(missed.sum())} key(s): the limb cannot reach")
    return moved


def _ease_lengths(T, gap, contacts, blend: float, longest: float) -> list[tuple[float, float]]:
    spans = sorted((c.start, c.end) for c in contacts)
    out = []
    for c in contacts:
        before = [e for s, e in spans if e < c.start]
        after = [s for s, e in spans if s > c.end]
        room_in = (c.start - max(before)) if before else longest
        room_out = (min(after) - c.end) if after else longest
        lengths = []
        for edge, room, side in ((c.start, room_in, -1.0), (c.end, room_out, 1.0)):
            reach = max(min(room, longest), blend)
            near = (side * (T - edge) >= -1.0) & (side * (T - edge) <= reach)
            spread = float(gap[near].max()) / EASE_RATE * 1.5 if near.any() else 0.0  # smoothstep's peak slope
            lengths.append(float(np.clip(max(blend, spread), 0.0, max(min(room, longest), min(blend, room)))))
        out.append(tuple(lengths))
    return out


def _solve_chain(rep, original, limb: LimbChain, T: np.ndarray, local: dict | None = None):
    """Local rotations putting the end effector at its original world position and orientation at times T, and
    where the limb cannot reach. `local`: the limb bones' edited rotations at T, where already read."""
    m = pose_matrices(rep, list(limb.bones), T, local)  # and their ancestors
    goal_pos, goal_rot = _goal(rep, original, limb.end, T, np.ones(len(T)), now=m[limb.end])
    H, K, A = (m[b][:, :3, 3] for b in (limb.upper, limb.lower, limb.end))
    R_u, R_l = _orthonormal(m[limb.upper][:, :3, :3]), _orthonormal(m[limb.lower][:, :3, :3])
    a, b = np.linalg.norm(K - H, axis=1), np.linalg.norm(A - K, axis=1)
    d = np.linalg.norm(goal_pos - H, axis=1)
    lo, hi = np.abs(a - b) * (1 + 1e-3) + 1e-9, (a + b) * REACH
    missed = d > hi * (1 + 1e-3)
    d = np.clip(d, lo, hi)
    to_u, to_e = H - K, A - K
    normal = _bend_axes(R_u, np.cross(to_u, to_e), a * b, to_e, _usual_bend_axis(original, limb))
    # The bend now, signed about that axis (negative: bent backwards), and the bend that reaches the goal.
    now = np.arctan2(np.einsum("ij,ij->i", np.cross(to_u, to_e), normal), np.einsum("ij,ij->i", to_u, to_e))
    cos_new = np.clip((a * a + b * b - d * d) / np.maximum(2 * a * b, 1e-12), -1, 1)
    # That bend changes from key to key no faster than the original's or the edit's plus the joint rate (soft IK's
    # trade near full stretch: the ankle stops a hair short on the line to its goal instead of the knee popping).
    was = fk(original, [limb.upper, limb.lower, limb.end], T)
    H0, K0, A0 = (was[bone][:, :3, 3] for bone in (limb.upper, limb.lower, limb.end))
    target = _joint_rate.limit_bend(np.arccos(cos_new), now, H0 - K0, A0 - K0, T)
    bend = rot.quat_to_matrix(rot.quat_exp(normal * (target - now)[:, None]))
    A_bent = K + np.einsum("nij,nj->ni", bend, A - K)
    align = rot.quat_to_matrix(rot.quat_between(A_bent - H, goal_pos - H))
    new_world = {limb.upper: align @ R_u, limb.lower: align @ bend @ R_l, limb.end: goal_rot}
    return _locals(rep, original, limb, T, new_world, m), missed


def _locals(rep, original, limb: LimbChain, T, new_world: dict, m: dict) -> dict[str, np.ndarray]:
    """Local rotations (quaternions) that give the chain bones their new world rotations, walking the parent chain
    (helper bones in between, like Rigify's MCH bones, keep their own rotations); `m` holds the edited pose
    matrices of the upper bone's ancestors at T. A toe takes its original local rotation, so it has its original
    orientation too."""
    sk = rep.skeleton
    order = [limb.end]
    while order[-1] != limb.upper:
        order.append(sk.parent(order[-1]))
    order.reverse()
    parent_of_upper = sk.parent(limb.upper)
    world = {}
    if parent_of_upper is not None:
        world[parent_of_upper] = _orthonormal(m[parent_of_upper][:, :3, :3])
    out = {}
    for bone in order:
        p = sk.parent(bone)
        rel = relative_rest(sk.rest[sk.index(p)], sk.rest[sk.index(bone)]) if p is not None else sk.rest[
            sk.index(bone)]
        base = (world[p] if p is not None else np.eye(3)) @ _orthonormal(rel[:3, :3])
        if bone in new_world:
            world[bone] = new_world[bone]
            out[bone] = rot.matrix_to_quat(np.einsum("nji,njk->nik", base, new_world[bone]))
        else:
            track = rep.rotation_track(bone)
            own = np.eye(3) if track is None else rot.quat_to_matrix(rotation(track, T))
            world[bone] = base @ own
    was = original.rotation_track(limb.toe) if limb.toe else None
    if was is not None:
        out[limb.toe] = rotation(was, T)
    return out


def _usual_bend_axis(original, limb: LimbChain) -> np.ndarray:
    """`usual_bend_axis` of the unedited motion (found once in a live edit)."""
    if getattr(original, "_memo_key", None) is None:
        return usual_bend_axis(original, limb)
    return memo.cached("usual bend axis", lambda: usual_bend_axis(original, limb), original._memo_key, limb.upper,
                       limb.lower, limb.end)


def usual_bend_axis(rep: UnderlyingRepresentation, limb: LimbChain) -> np.ndarray:
    """The way the knee (or elbow) bends in this motion, in the upper bone's own frame: the mean normal of the
    limb's plane over the frames where it is clearly bent (the bone's X axis if it never is)."""
    frames = sample_frames(rep, None)
    m = fk(rep, [limb.upper, limb.lower, limb.end], frames)
    H, K, A = (m[b][:, :3, 3] for b in (limb.upper, limb.lower, limb.end))
    cross = np.cross(H - K, A - K)
    scale = np.linalg.norm(H - K, axis=1) * np.linalg.norm(A - K, axis=1)
    bent = np.linalg.norm(cross, axis=1) > 0.17 * np.maximum(scale, 1e-12)  # bent by more than 10 degrees
    if not bent.any():
        return np.array([1.0, 0.0, 0.0])
    normal = cross[bent] / np.linalg.norm(cross[bent], axis=1)[:, None]
    local = np.einsum("nji,nj->ni", _orthonormal(m[limb.upper][bent][:, :3, :3]), normal).mean(axis=0)
    n = np.linalg.norm(local)
    return local / n if n > 1e-6 else np.array([1.0, 0.0, 0.0])


def _bend_axes(R_u: np.ndarray, cross: np.ndarray, scale: np.ndarray, lower: np.ndarray,
               usual: np.ndarray) -> np.ndarray:
    """The knee's (or elbow's) bend axis at each key: the limb plane's normal where the limb is clearly bent the
    usual way; where it is nearly straight, or bent backwards (an edit can push a straight knee past straight),
    the motion's usual axis, in the upper bone's frame, square to the lower bone."""
    strength = np.linalg.norm(cross, axis=1) / np.maximum(scale, 1e-12)
    normal = cross / np.maximum(np.linalg.norm(cross, axis=1), 1e-12)[:, None]
    world = np.einsum("nij,j->ni", R_u, usual)
    along = lower / np.maximum(np.linalg.norm(lower, axis=1), 1e-12)[:, None]
    world = world - along * np.einsum("ij,ij->i", world, along)[:, None]
    world /= np.maximum(np.linalg.norm(world, axis=1), 1e-12)[:, None]
    plane = (strength > 0.05) & (np.einsum("ij,ij->i", normal, world) > 0)
    return np.where(plane[:, None], normal, world)


def _hold_control(rep, original, control: IkControl, contacts, blend: float) -> set[str]:
    """An IK control takes its eased original armature-space matrix: new local = (parent frame)^-1 @ goal."""
    sk = rep.skeleton
    loc, r = _ik_tracks(rep, control.bone)
    _align_keys([t for t in (loc, r) if t is not None], contacts)
    moved = set()
    parent = sk.parent(control.bone)
    rest = sk.rest[sk.index(control.bone)]
    rel = relative_rest(sk.rest[sk.index(parent)], rest) if parent is not None else rest
    for track in (loc, r):
        if track is None:
            continue
        w = weights(track.times, contacts, blend)
        rows = np.flatnonzero(w > 0)
        if len(rows) == 0:
            continue
        T = track.times[rows]
        pos, R = _goal(rep, original, control.bone, T, w[rows])
        base = (pose_matrices(rep, [parent], T)[parent] if parent is not None else np.eye(4)) @ rel
        goal = np.tile(np.eye(4), (len(T), 1, 1))
        goal[:, :3, :3], goal[:, :3, 3] = R, pos
        basis = np.linalg.inv(base) @ goal
        if track is loc:
            # The basis is translation(location) @ rotation: the location is the basis's own translation.
            delta = basis[:, :3, 3] - track.values[rows]
            if np.abs(delta).max() > 0:
                track.writable("values", "handle_left", "handle_right")
                track.values[rows] += delta
                track.handle_left[rows, :, 1] += delta
                track.handle_right[rows, :, 1] += delta
                moved.add(control.bone)
        elif _write_rotations(track, rows, rot.matrix_to_quat(_orthonormal(basis[:, :3, :3]))):
            moved.add(control.bone)
    return moved
