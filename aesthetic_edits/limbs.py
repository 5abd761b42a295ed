# SPDX-License-Identifier: GPL-3.0-or-later
"""Finding the arm chains that extent edits work on, on common rigs, by name and hierarchy.

Recognised: Rigify FK controls (`upper_arm_fk.L`), Rigify/metarig names (`upper_arm.L`), BVH/CMU and Mixamo names
(`LeftArm`, `LeftForeArm`, `LeftHand`, `LeftShoulder`), classic BVH names (`LeftCollar > LeftShoulder > LeftElbow >
LeftWrist`), the Bandai-Namco names (`UpperArm_L`, `LowerArm_L`), and generic `.L`/`.R`, `_L`/`_R`, Left/Right
conventions. A chain can always be given explicitly instead; `check_chain` then makes sure it follows the hierarchy.

`Shoulder` means the collar in Mixamo's convention (`LeftShoulder > LeftArm`) and the upper arm in the classic BVH
one (`LeftCollar > LeftShoulder > LeftElbow`). The hierarchy tells them apart: a shoulder-named bone is the upper arm
only when the forearm (elbow) hangs from it with no arm-named bone between, and then a collar-named bone above it is
the collar.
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
# What the finder looks for, in words (for the message when no arm is found).
LOOKED_FOR = ("upper arm: upper_arm, UpperArm, Arm, humerus (or Shoulder directly above an Elbow/ForeArm); "
              "forearm: forearm, ForeArm, LowerArm, Elbow, radius; hand: Hand, Wrist; collar: Shoulder, Clavicle, "
              "Collar; each with a side marker (.L/.R, _L/_R, L_/R_, Left/Right)")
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
    """How well a bone name fits a role: 0 no fit, higher better (FK controls beat plain names). A shoulder-named
    bone fits the upper arm weakly (classic BVH names); `find_arm_chains` takes it only where the hierarchy says so."""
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
    if role == "upper" and plain in ("shoulder",):
        return 1
    return 0


def find_arm_chains(skeleton: Skeleton, candidates: list[str] | None = None) -> list[ArmChain]:
    """Left and right arm chains found by name and checked against the hierarchy (found once per skeleton: a
    skeleton does not change)."""
    if candidates is None:
        found = skeleton.__dict__.get("_arm_chains")
        if found is None:
            found = skeleton.__dict__["_arm_chains"] = tuple(_find_arm_chains(skeleton, skeleton.names))
        return list(found)
    return _find_arm_chains(skeleton, candidates)


def _find_arm_chains(skeleton: Skeleton, names: list[str]) -> list[ArmChain]:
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
                between = skeleton.ancestors(fore)[:skeleton.ancestors(fore).index(upper)]
                if any(_score(b, "upper") > _score(upper, "upper") for b in between):
                    continue  # a shoulder above an arm bone is the collar (Mixamo), not the upper arm
                collars = [c for c in best["collar"] if c != upper and (c in skeleton.ancestors(upper) or
                           skeleton.effective_parents([c, upper]).get(upper) == c)]
                chains.append(ArmChain(side, upper, fore, hands[0] if hands else None,
                                       collars[0] if collars else None))
                break
            else:
                continue
            break
    return chains


def check_chain(skeleton: Skeleton, chain: ArmChain) -> None:
    """Raise ValueError unless the chain's bones exist, are all different and run parent to child: the collar (if
    any) above the upper arm, the upper arm an ancestor of the forearm, the forearm an ancestor of the hand."""
    bones = [b for b in (chain.collar, chain.upper, chain.fore, chain.hand) if b]
    missing = [b for b in bones if b not in skeleton]
    if missing:
        raise ValueError(f"no bone(s) named {', '.join(missing)} for the arm chains")
    repeated = sorted({b for b in bones if bones.count(b) > 1})
    if repeated:
        raise ValueError(f"arm chain '{', '.join(bones)}' names {', '.join(repeated)} more than once")
    for above, below in zip(bones, bones[1:]):
        if above not in skeleton.ancestors(below):
            raise ValueError(f"arm chain '{', '.join(bones)}' does not run from parent to child: '{above}' is not "
                             f"above '{below}' in the hierarchy (give upper arm, forearm, hand in that order)")


def check_chains(skeleton: Skeleton, chains: list[ArmChain], animated: set[str] | frozenset[str] = frozenset()
                 ) -> None:
    """`check_chain` on each, and more: no bone in two chains (an arm given twice would be edited twice), and no
    animated bone skipped between two of a chain's bones (`upper_arm, hand` skipping the keyed forearm would edit a
    joint that is not the elbow)."""
    seen: dict[str, int] = {}
    for n, chain in enumerate(chains):
        check_chain(skeleton, chain)
        for bone in chain.bones:
            if bone in seen:
                raise ValueError(f"bone '{bone}' is in two arm chains (chains {seen[bone] + 1} and {n + 1}): give "
                                 "each arm once")
            seen[bone] = n
        links = [b for b in (chain.collar, chain.upper, chain.fore, chain.hand) if b]
        for above, below in zip(links, links[1:]):
            between = skeleton.ancestors(below)
            between = between[:between.index(above)]
            skipped = [b for b in between if b in animated]
            if skipped:
                raise ValueError(f"arm chain '{', '.join(links)}' skips the animated bone '{skipped[-1]}' between "
                                 f"'{above}' and '{below}': name it in the chain")


def parse_arm_chains(text: str) -> list[ArmChain]:
    """The Arm Chains field and scripts' `arm_chains`: 'upper, forearm[, hand]' per arm, arms separated by ';'
    ('' gives no chains: the arms are found by name)."""
    chains = []
    for i, part in enumerate(p for p in text.split(";") if p.strip()):
        names = [n.strip() for n in part.split(",") if n.strip()]
        if len(names) not in (2, 3):
            raise ValueError(f"arm chain '{part.strip()}' needs 'upper, forearm[, hand]'")
        chains.append(ArmChain(side=side_of(names[0]) or str(i), upper=names[0], fore=names[1],
                               hand=names[2] if len(names) == 3 else None))
    return chains


def chains_of(value) -> list[ArmChain]:
    """Extent's `arm_chains` parameter as a list: an ArmChain list as given, text parsed, None none."""
    if value is None:
        return []
    if isinstance(value, str):
        return parse_arm_chains(value)
    return list(value)
