# SPDX-License-Identifier: GPL-3.0-or-later
"""Contacts: when an end effector (a foot, or a hand on a table) is planted, found from the unedited motion.

Leg chains are found by name and hierarchy like the arm chains in `limbs` (Rigify FK and IK controls, metarig,
BVH/CMU, Mixamo, Bandai-Namco and generic names). A foot is in contact where it is low (near the lowest height its
take reaches, relative to the leg's length) and slow (relative to how fast that foot moves over the take), with
hysteresis and a minimum duration so contacts do not flicker. "Up" is read from the motion itself, from the feet
towards the hips, so any rig scale and up axis works. Contacts the user sets per bone and frame range are plain data
(`{bone: [[start, end], ...]}`) handled here too.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from .kinematics import pose_matrices
from .representation import UnderlyingRepresentation
from .skeleton import Skeleton, is_mechanism, side_of

_LEG_ROLES = {
    "thigh": ("thigh", "upleg", "upperleg", "femur", "hip", "upthigh"),
    "shin": ("shin", "leg", "lowerleg", "knee", "calf", "tibia", "lowleg"),
    "foot": ("foot", "ankle"),
    "toe": ("toe", "toes", "toebase", "ball"),
}
_AVOID = ("_tweak", "_parent", "_target", "_pole", "twist", "_master", "heel", "_spin", "roll", "joint", "vis")

# Detection thresholds, relative to the leg's length and to the foot's own speeds over the take.
LOW = 0.10  # within this fraction of the leg's length above the lowest height the feet reach
SLOW = 0.7  # below this fraction of the geometric mean of the foot's slow and fast speeds (10th, 90th percentile)
SLOW_FLOOR = 0.02  # ... or below this many leg lengths per second, whichever is more
HYSTERESIS = 1.5  # once planted, a contact holds while within these thresholds times this
MIN_SECONDS = 0.1  # shorter contacts are dropped, and shorter gaps bridged
STILL = 1e-6  # leg lengths per second: a foot this slow is held, not moving


@dataclass(frozen=True)
class LimbChain:
    """Two bones and an end effector: thigh, shin, foot (and toe), or upper arm, forearm, hand."""

    side: str
    upper: str
    lower: str
    end: str
    toe: str | None = None
    kind: str = "leg"  # "leg" or "arm"

    @property
    def bones(self) -> tuple[str, ...]:
        return tuple(b for b in (self.upper, self.lower, self.end, self.toe) if b)


@dataclass(frozen=True)
class IkControl:
    """An IK control that places an end effector directly (Rigify's `foot_ik.L`): contacts move it, not FK bones."""

    side: str
    bone: str
    kind: str = "leg"


def _core(name: str) -> str:
    name = name.split(":")[-1]
    name = re.sub(r"([._\-\s])([LlRr])$", "", name)
    name = re.sub(r"^([LlRr])([._\-\s])", "", name)
    name = re.sub(r"(Left|Right|left|right|LEFT|RIGHT)", "", name)
    name = re.sub(r"^[LR](?=[A-Z])", "", name)  # CMU's LHipJoint
    return name.lower()


def _plain(name: str) -> str:
    core = _core(name).replace("_fk", "").replace("_ik", "")
    return re.sub(r"\d+$", "", core.replace("_", "").replace(".", "").replace("-", "").replace(" ", ""))


def _fits(name: str, role: str) -> int:
    """0 no fit; 3 a Rigify FK control; 2 a plain name."""
    low = name.lower()
    if is_mechanism(name) or any(tag in low for tag in _AVOID) or "_ik" in low or "ik_" in low:
        return 0
    if _plain(name) in _LEG_ROLES[role]:
        return 3 if "_fk" in low else 2
    # A character prefix before the role ('Char_UpperLeg_L', 'Hero.Foot_L'): the rest of the name must fit exactly.
    parts = [p for p in re.split(r"[._\-\s]+", _core(name)) if p]
    for i in range(1, len(parts)):
        if _plain("_".join(parts[i:])) in _LEG_ROLES[role]:
            return 1
    return 0


def find_leg_chains(skeleton: Skeleton) -> list[LimbChain]:
    """Left and right legs, thigh > shin > foot (> toe), found by name and checked against the hierarchy (once per
    skeleton: a skeleton does not change)."""
    found = skeleton.__dict__.get("_leg_chains")
    if found is None:
        found = skeleton.__dict__["_leg_chains"] = tuple(_find_leg_chains(skeleton))
    return list(found)


def _find_leg_chains(skeleton: Skeleton) -> list[LimbChain]:
    chains = []
    for side in ("L", "R"):
        on_side = [n for n in skeleton.names if side_of(n) == side]
        feet = sorted((n for n in on_side if _fits(n, "foot")), key=lambda n: (-_fits(n, "foot"), skeleton.depth(n)))
        for foot in feet:
            above = [a for a in skeleton.ancestors(foot) if not is_mechanism(a)]
            shin = next((a for a in above if _fits(a, "shin")), None)
            if shin is None:
                continue
            thigh = next((a for a in skeleton.ancestors(shin) if _fits(a, "thigh") and not is_mechanism(a)), None)
            if thigh is None:
                continue
            toes = [n for n in on_side if _fits(n, "toe") and foot in skeleton.ancestors(n)]
            toes.sort(key=lambda n: (-_fits(n, "toe"), skeleton.depth(n)))
            chains.append(LimbChain(side, thigh, shin, foot, toes[0] if toes else None))
            break
    return chains


def find_ik_controls(skeleton: Skeleton, animated: set[str]) -> list[IkControl]:
    """Animated Rigify-style foot IK controls (`foot_ik.L`), which place the foot themselves."""
    out = []
    for name in skeleton.names:
        if name in animated and not is_mechanism(name) and re.match(r"^foot_ik[._\-]", name) and side_of(name):
            out.append(IkControl(side_of(name), name))
    return out


def fk(rep: UnderlyingRepresentation, bones, times: np.ndarray) -> dict[str, np.ndarray]:
    """`pose_matrices`, remembered per bone and frames on a representation that is never edited (one with a
    `_fk_cache` dict, such as the unedited motion the Contacts property compares with)."""
    cache = getattr(rep, "_fk_cache", None)
    if cache is None:
        return pose_matrices(rep, list(bones), times)
    return fk_remembered(rep, bones, times, cache)


def fk_remembered(rep: UnderlyingRepresentation, bones, times: np.ndarray, known: dict) -> dict[str, np.ndarray]:
    """`pose_matrices` of the bones at `times`, remembered in `known` per frames and bone: only valid while no key
    of `rep` changes (the caller owns `known` and drops it then)."""
    times = np.asarray(times, dtype=np.float64)
    at = known.setdefault(times.tobytes(), {})
    missing = [b for b in bones if b not in at]
    if missing:
        at.update(pose_matrices(rep, missing, times))
    return {b: at[b] for b in bones}


@dataclass(frozen=True)
class Contact:
    bone: str
    start: float  # first frame of the contact (inclusive)
    end: float  # last frame (inclusive)
    source: str = "found"  # "found" or "set" (by the user)


def sample_frames(rep: UnderlyingRepresentation, bones) -> np.ndarray:
    """Every whole frame from the first key to the last over the tracks that move these bones (or any track)."""
    tracks = [t for t in rep.tracks if t.dof.bone is not None and len(t.times)]
    if not tracks:
        return np.zeros(0)
    lo = min(float(t.times[0]) for t in tracks)
    hi = max(float(t.times[-1]) for t in tracks)
    return np.arange(np.ceil(lo - 1e-6), np.floor(hi + 1e-6) + 1.0)


def up_axis(positions_hip: np.ndarray, positions_feet: list[np.ndarray], leg_length: float) -> np.ndarray:
    """The motion's up direction: from the feet towards the hips, on average over the take, made square to the
    direction the body travels (a walker leans into the walk, but walks on the floor)."""
    feet = np.mean(positions_feet, axis=0)
    v = (positions_hip - feet).mean(axis=0)
    n = np.linalg.norm(v)
    v = v / n if n > 1e-12 else np.array([0.0, 0.0, 1.0])
    travel = positions_hip[-1] - positions_hip[0]
    if np.linalg.norm(travel) > 0.5 * leg_length:
        d = travel / np.linalg.norm(travel)
        v = v - d * (v @ d)
        v /= np.linalg.norm(v)
    return v


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of every run of True."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1))


def planted(height: np.ndarray, speed: np.ndarray, low: float, slow: float, min_frames: int) -> np.ndarray:
    """Contact frames with hysteresis: enter where low and slow, stay while within the looser thresholds; short
    gaps are bridged and short contacts dropped."""
    strict = (height <= low) & (speed <= slow)
    loose = (height <= low * HYSTERESIS) & (speed <= slow * HYSTERESIS)
    out = np.zeros(len(height), dtype=bool)
    for a, b in _runs(loose):
        if strict[a:b + 1].any():
            out[a:b + 1] = True
    for a, b in _runs(~out):
        if 0 < a and b < len(out) - 1 and b - a + 1 < min_frames:
            out[a:b + 1] = True
    for a, b in _runs(out):
        if b - a + 1 < min_frames:
            out[a:b + 1] = False
    return out


@dataclass
class FootSignals:
    frames: np.ndarray
    height: dict[str, np.ndarray]  # per foot bone, above the lowest height the feet reach
    speed: dict[str, np.ndarray]  # per foot bone, in leg lengths per second
    up: np.ndarray
    leg_length: dict[str, float]
    positions: dict[str, np.ndarray] | None = None  # per foot bone, (frames, 3) world positions


def foot_signals(rep: UnderlyingRepresentation, legs: list[LimbChain], frames: np.ndarray | None = None,
                 hips: dict[str, str] | None = None) -> FootSignals:
    """Height and speed of each foot over the take, from numpy FK over the tracks. `hips` names, per foot, the
    bone that carries the body (the thigh by default; Rigify's `torso` for IK-keyed feet)."""
    sk = rep.skeleton
    frames = sample_frames(rep, None) if frames is None else np.asarray(frames, dtype=np.float64)
    hip_of = {leg.end: (hips or {}).get(leg.end, leg.upper) for leg in legs}
    bones = [b for leg in legs for b in (hip_of[leg.end], leg.end) + ((leg.toe,) if leg.toe else ())]
    mats = fk(rep, bones, frames)
    hips = np.mean([mats[hip_of[leg.end]][:, :3, 3] for leg in legs], axis=0)
    rough = float(np.mean([sk.lengths[sk.index(leg.upper)] + sk.lengths[sk.index(leg.lower)] for leg in legs]))
    up = up_axis(hips, [mats[leg.end][:, :3, 3] for leg in legs], rough)
    heights, speeds, lengths, places = {}, {}, {}, {}
    low_points = {}
    for leg in legs:
        length = float(sk.lengths[sk.index(leg.upper)] + sk.lengths[sk.index(leg.lower)])
        if length <= 1e-9:
            length = float(np.linalg.norm(sk.head(leg.end) - sk.head(leg.upper))) or 1.0
        p = mats[leg.end][:, :3, 3]
        places[leg.end] = p
        h = p @ up
        if leg.toe:  # a foot on its toes is down too: the lower of heel-end and toe counts
            h = np.minimum(h, mats[leg.toe][:, :3, 3] @ up)
        low_points[leg.end] = h
        v = np.gradient(p, axis=0) * rep.fps if len(frames) > 2 else np.zeros_like(p)
        if len(v) > 4:  # a 3-frame average: capture noise is not movement
            v = np.vstack([v[:1], (v[:-2] + v[1:-1] + v[2:]) / 3.0, v[-1:]])
        speeds[leg.end] = np.linalg.norm(v, axis=1) / length
        lengths[leg.end] = length
    floor = min(np.percentile(h, 2) for h in low_points.values()) if low_points else 0.0
    for leg in legs:
        heights[leg.end] = (low_points[leg.end] - floor) / lengths[leg.end]
    return FootSignals(frames, heights, speeds, up, lengths, places)


def detect_foot_contacts(rep: UnderlyingRepresentation, legs: list[LimbChain] | None = None,
                         frames: np.ndarray | None = None, hips: dict[str, str] | None = None) -> list[Contact]:
    """The contacts of each foot over the take (frames inclusive)."""
    legs = find_leg_chains(rep.skeleton) if legs is None else legs
    if not legs:
        return []
    s = foot_signals(rep, legs, frames, hips)
    min_frames = max(2, int(round(MIN_SECONDS * rep.fps)))
    out = []
    for leg in legs:
        speed = s.speed[leg.end]
        moving = _without_still_ends(speed)
        slow = max(SLOW * float(np.sqrt(np.percentile(moving, 10) * np.percentile(moving, 90))), SLOW_FLOOR)
        mask = planted(s.height[leg.end], speed, LOW, slow, min_frames)
        step = HYSTERESIS * slow * s.leg_length[leg.end] / rep.fps  # a planted foot's most travel in a frame
        mask = _held_edges(mask, s.positions[leg.end], s.height[leg.end], step)
        out += [Contact(leg.end, float(s.frames[a]), float(s.frames[b])) for a, b in _runs(mask)]
    return out


def _without_still_ends(speed: np.ndarray) -> np.ndarray:
    """A foot's speeds without the frames at the take's start and end where it does not move at all: holds before
    the first key or after the last (a succession's delayed joints leave one several frames long) say nothing of
    how slowly this foot moves when planted, yet they would pull its slow speed to zero and every real contact of
    a capture would read as moving."""
    moves = np.flatnonzero(speed > STILL)
    if len(moves) < 2:
        return speed
    return speed[moves[0]:moves[-1] + 1]


def _held_edges(mask: np.ndarray, p: np.ndarray, height: np.ndarray, step: float) -> np.ndarray:
    """Each contact grown to the frames next to it where the foot already stands (or still stands) where it is
    planted: the smoothed speed (central differences, averaged over 3 frames) spreads the motion next to a contact
    into its first and last frames. A foot keyed every 2 frames lands on a key but reads as moving for a frame or
    two after it, so the hold would start late; on an edited result the earlier edit's ease just outside a contact
    makes it a frame shorter at each end, so a second edit would move those frames. A frame is added while the foot
    moves from it to the contact's side at most `step` (what the hysteresis lets a planted foot travel in a frame)
    and is low."""
    out = mask.copy()
    moves = np.linalg.norm(np.diff(p, axis=0), axis=1) <= step  # frame k to k+1 is slow
    low = height <= LOW * HYSTERESIS
    for a, b in _runs(mask):
        k = a - 1
        while k >= 0 and not out[k] and moves[k] and low[k]:
            out[k] = True
            k -= 1
        k = b + 1
        while k < len(out) and not out[k] and moves[k - 1] and low[k]:
            out[k] = True
            k += 1
    return out


def parse_user_contacts(data: dict | None) -> list[Contact]:
    """User-set contacts, `{bone: [[start, end], ...]}` (frames inclusive), as Contacts; bad entries raise."""
    if data is not None and not isinstance(data, dict):
        raise ValueError(f"user contacts are {{bone: [[first, last], ...]}}, not {data!r}")
    out = []
    for bone, ranges in (data or {}).items():
        for pair in ranges:
            if isinstance(pair, (str, bytes)) or len(pair) != 2:
                raise ValueError(f"contact of '{bone}' needs [first, last] frames, not {pair!r}")
            start, end = float(pair[0]), float(pair[1])
            if not (np.isfinite(start) and np.isfinite(end)) or end < start:
                raise ValueError(f"contact of '{bone}' has a bad frame range {pair!r}")
            out.append(Contact(str(bone), start, end, "set"))
    return out


def weights(frames: np.ndarray, contacts: list[Contact], blend: float,
            blends: list[tuple[float, float]] | None = None) -> np.ndarray:
    """How much a contact holds at each frame: 1 during it, easing to 0 over `blend` frames outside it (or over
    each contact's own (in, out) frames in `blends`)."""
    w = np.zeros(len(frames))
    for k, c in enumerate(contacts):
        inside = (frames >= c.start - 1e-6) & (frames <= c.end + 1e-6)
        w[inside] = 1.0
        ease_in, ease_out = blends[k] if blends is not None else (blend, blend)
        for x, length in (((c.start - frames), ease_in), ((frames - c.end), ease_out)):
            if length <= 0:
                continue
            x = x / length
            ramp = (x > 0) & (x < 1)
            s = 1.0 - x[ramp]
            w[ramp] = np.maximum(w[ramp], s * s * (3 - 2 * s))  # smoothstep: no kink where it joins
    return w


def slide(positions: np.ndarray, frames: np.ndarray, contacts: list[Contact], up: np.ndarray) -> float:
    """How far the end effectors travel sideways (along the floor) during the contacts: the sum over contacts of
    the horizontal path length of `positions[bone]` ((n, 3) at `frames`) between the contact's first and last
    frame. What a planted foot should not do more than the original did."""
    total = 0.0
    for c in contacts:
        sel = (frames >= c.start - 1e-6) & (frames <= c.end + 1e-6)
        p = positions[c.bone][sel]
        if len(p) < 2:
            continue
        d = np.diff(p, axis=0)
        d -= np.outer(d @ up, up)
        total += float(np.linalg.norm(d, axis=1).sum())
    return total
