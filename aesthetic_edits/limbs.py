# SPDX-License-Identifier: GPL-3.0-or-later
"""Finding the arm chains that extent edits work on, on common rigs, by name and hierarchy.

Recognised: Rigify FK controls (`upper_arm_fk.L`), Rigify/metarig names (`upper_arm.L`), BVH/CMU and Mixamo names
(`LeftArm`, `LeftForeArm`, `LeftHand`, `LeftShoulder`), the Bandai-Namco names (`UpperArm_L`, `LowerArm_L`),
and generic `.L`/`.R`, `_L`/`_R`, Left/Right conventions. A chain can always be given explicitly instead.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from .skeleton import Skeleton, is_mechanism, side_of

_ROLES = {
    "collar": ("shoulder", "clavicle", "collar", "collarbone"),
    "upper": ("upperarm", "arm", "humerus", "uparm"),
    "fore": ("forearm", "lowerarm", "radius", "elbow", "lowarm"),
    "hand": ("hand", "wrist"),
}
_AVOID = ("_ik", "_tweak", "_parent", "_target", "_pole", "ik_", "twist", "_master", "index", "thumb", "finger")


@dataclass(frozen=True)
class ArmChain:
    side: str
    upper: str
    fore: str
    hand: str | None = None  # without a hand bone the wrist is the forearm's tail
    collar: str | None = None

    @property
    def bones(self) -> tuple[str, ...]:
        return tuple(b for b in (self.collar, self.upper, self.fore, self.hand) if b)


def _core(name: str) -> str:
    """A name without prefix, side marker and separators: 'mixamorig:LeftForeArm' -> 'forearm'."""
    name = name.split(":")[-1]
    name = re.sub(r"([._\-\s])([LlRr])$", "", name)
    name = re.sub(r"^([LlRr])([._\-\s])", "", name)
    name = re.sub(r"(Left|Right|left|right|LEFT|RIGHT)", "", name)
    return name.lower()


def _score(name: str, role: str) -> int:
    """How well a bone name fits a role: 0 no fit, higher better (FK controls beat plain names)."""
    if is_mechanism(name):
        return 0
    low = name.lower()
    core = _core(name)
    if any(tag in low for tag in _AVOID):
        return 0
    plain = core.replace("_fk", "").replace("_", "").replace(".", "")
    plain = re.sub(r"\d+$", "", plain)
    if plain in _ROLES[role]:
        return 3 if "_fk" in core else 2
    return 0


def find_arm_chains(skeleton: Skeleton, candidates: list[str] | None = None) -> list[ArmChain]:
    """Left and right arm chains found by name and checked against the hierarchy."""
    names = candidates if candidates is not None else skeleton.names
    chains = []
    for side in ("L", "R"):
        on_side = [n for n in names if side_of(n) == side]
        best = {}
        for role in _ROLES:
            scored = sorted(((_score(n, role), -skeleton.depth(n), n) for n in on_side), reverse=True)
            scored = [s for s in scored if s[0] > 0]
            best[role] = [s[2] for s in scored]
        for upper in best["upper"]:
            for fore in best["fore"]:
                if upper not in skeleton.ancestors(fore):
                    continue
                hands = [h for h in best["hand"] if fore in skeleton.ancestors(h)]
                collars = [c for c in best["collar"] if c in skeleton.ancestors(upper) or
                           skeleton.effective_parents([c, upper]).get(upper) == c]
                chains.append(ArmChain(side, upper, fore, hands[0] if hands else None,
                                       collars[0] if collars else None))
                break
            else:
                continue
            break
    return chains
