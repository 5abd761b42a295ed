# SPDX-License-Identifier: GPL-3.0-or-later
"""Segment masses from a total character mass: human segment fractions where the bone names are recognised,
capsule volume otherwise (numpy only).

The fractions are de Leva's (1996) adjustment of Zatsiorsky's data for adult men, per segment and side: head and
neck 6.94 %, trunk 43.46 % (pelvis, spine, chest, shoulders), upper arm 2.71 %, forearm 1.62 %, hand 0.61 % (with
its fingers), thigh 14.16 %, shank 4.33 %, foot 1.37 % (with its toes). A segment's share is split over the bones of
that segment and side by length. Names are matched after stripping Rigify's `DEF-`/`ORG-`, Mixamo's `mixamorig:` and
similar prefixes, so Rigify, BVH (CMU, Mixamo, Bandai-Namco) and this extension's default character are recognised.
Bones no segment claims get their capsule's volume at 1000 kg/m^3. A rig is "recognised" when at least three
segments are found; otherwise every bone is weighed by volume and the total scaled to the character's mass.
"""

from __future__ import annotations

import re

import numpy as np

FRACTIONS = {"head": 0.0694, "trunk": 0.4346, "upper_arm": 0.0271, "forearm": 0.0162, "hand": 0.0061,
             "thigh": 0.1416, "shank": 0.0433, "foot": 0.0137}
PAIRED = {"upper_arm", "forearm", "hand", "thigh", "shank", "foot"}
DENSITY = 1000.0

# first match wins, so the more specific names come first
_PATTERNS = (
    ("hand", r"thumb|index|middle|ring|pinky|little|finger|palm|^f_|hand|wrist|carpal"),
    ("forearm", r"forearm|lowerarm|lower_arm|lower arm|radius|ulna|elbow"),
    ("foot", r"toe|foot|ankle|heel"),
    ("shank", r"shin|calf|lowerleg|lower_leg|lower leg|tibia|knee|^(left|right|l|r)?[_. ]?leg\b"),
    ("thigh", r"thigh|upleg|upperleg|upper_leg|upper leg|femur"),
    ("upper_arm", r"upperarm|upper_arm|upper arm|humerus|shldr|^(left|right|l|r)?[_. ]?arm\b"),
    ("head", r"head|neck|jaw|skull|eye|face|brow|lip|ear|nose|cheek|chin|teeth|tongue"),
    ("trunk", r"hip|pelvis|spine|chest|torso|abdomen|belly|back|waist|clavicle|collar|shoulder|breast|thorax|"
              r"lumbar|root"),
)
_PREFIX = re.compile(r"^(def|org|mch|mixamorig\d*|bip\d*|b)[-_:. ]+", re.IGNORECASE)
_SIDE_WORD = re.compile(r"(left|right)", re.IGNORECASE)


def segment_of(name: str) -> str | None:
    """The body segment a bone's name says it belongs to, or None."""
    base = _PREFIX.sub("", name)
    base = re.sub(r"([a-z])([A-Z])", r"\1_\2", base).lower()  # LeftUpLeg -> left_up_leg
    base = base.replace("up_leg", "upleg").replace("fore_arm", "forearm").replace("up_arm", "upperarm")
    base = re.sub(r"[._ ](l|r|left|right)(\.\d+)?$", "", base)
    base = re.sub(r"^(l|r)(?=(humerus|radius|wrist|hand|femur|tibia|foot|toes|thigh|shin|clavicle|shldr|"
                  r"forearm|upperarm|shoulder|collar|hip|uparm|loarm|thigh))", "", base)
    for segment, pattern in _PATTERNS:
        if re.search(pattern, base):
            return segment
    return None


def capsule_volume(length: np.ndarray, radius: np.ndarray) -> np.ndarray:
    return np.pi * radius ** 2 * length + 4.0 / 3.0 * np.pi * radius ** 3


def masses(names: list[str], lengths: np.ndarray, radii: np.ndarray, sides: np.ndarray, total: float
           ) -> tuple[np.ndarray, bool]:
    """(mass per bone in kg, recognised). `sides` is -1, 0 or +1 per bone (right, centre, left) for the paired
    segments' split."""
    segments = [segment_of(n) for n in names]
    volume = capsule_volume(np.asarray(lengths, float), np.asarray(radii, float))
    recognised = len({s for s in segments if s is not None}) >= 3
    if not recognised:
        return total * volume / volume.sum(), False
    out = DENSITY * volume
    weight = np.maximum(np.asarray(lengths, float), 1e-3)
    groups: dict[tuple, list[int]] = {}
    for i, seg in enumerate(segments):
        if seg is not None:
            groups.setdefault((seg, int(sides[i]) if seg in PAIRED else 0), []).append(i)
    for (seg, side), members in groups.items():
        share = FRACTIONS[seg] * total * (1.0 if seg in PAIRED else 1.0)
        if seg in PAIRED and side == 0:  # a paired segment on the centre line: both sides' share
            share *= 2.0
        w = weight[members]
        out[members] = share * w / w.sum()
    # A segment the rig lacks (a take without hands, a simulation of the arms only) keeps its share out of the
    # model: the bodies simulated weigh what those parts of a character of `total` kg weigh.
    return out, True
