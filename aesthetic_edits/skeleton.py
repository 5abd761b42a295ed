# SPDX-License-Identifier: GPL-3.0-or-later
"""The character's joint hierarchy, built from any armature (no fixed humanoid).

Succession needs each joint's depth in the hierarchy, symmetric branches need equal depths, and extent needs the arm
chains. Rigs such as Rigify hide the anatomical hierarchy behind mechanism bones (`MCH-`, `ORG-`), so depths are
measured over the *joint set* an edit works on: a joint's effective parent is its nearest ancestor in that set,
looking through a bone's `ORG-` twin where the rig has one.
"""

from __future__ import annotations

import re
from collections import deque
from dataclasses import dataclass, field

import numpy as np

_SIDE_PATTERNS = (
    (re.compile(r"([._\-\s])([LlRr])$"), "suffix"),  # hand.L, hand_R
    (re.compile(r"^([LlRr])([._\-\s])"), "prefix"),  # L_hand
    (re.compile(r"(Left|Right|left|right|LEFT|RIGHT)"), "word"),  # LeftHand, hand_left
)
_RIGIFY_MECHANISM = ("ORG-", "MCH-", "DEF-", "VIS_", "WGT-")
_CONTROL_SUFFIXES = ("_fk", "_ik", "_tweak", "_master", "_parent", "_target")
# Rigify's torso controls do not share a name with the spine bones they drive (human metarig spine, .003 = chest).
_RIGIFY_TORSO = {"hips": "ORG-spine", "chest": "ORG-spine.003", "neck": "ORG-spine.004", "head": "ORG-spine.006"}


def side_of(name: str) -> str | None:
    """'L', 'R' or None, from the common naming conventions."""
    for pattern, kind in _SIDE_PATTERNS:
        match = pattern.search(name)
        if match:
            letter = match.group(2) if kind == "suffix" else match.group(1)
            return "L" if letter[0] in "Ll" else "R"
    return None


def mirror_name(name: str) -> str | None:
    """The name of the bone on the other side, or None for a centre bone."""
    swaps = {"L": "R", "l": "r", "R": "L", "r": "l", "Left": "Right", "Right": "Left", "left": "right",
             "right": "left", "LEFT": "RIGHT", "RIGHT": "LEFT"}
    for pattern, kind in _SIDE_PATTERNS:
        match = pattern.search(name)
        if match:
            group = 2 if kind == "suffix" else 1
            start, end = match.span(group)
            return name[:start] + swaps[match.group(group)] + name[end:]
    return None


def is_mechanism(name: str) -> bool:
    """True for Rigify's internal bones, which animators never key."""
    return name.startswith(_RIGIFY_MECHANISM)


@dataclass
class Skeleton:
    """Bones with parents and rest frames; all matrices are armature space (4x4, float64)."""

    names: list[str]
    parents: np.ndarray  # (J,) int, -1 for a root
    rest: np.ndarray  # (J, 4, 4) bone rest matrices in armature space (Blender's Bone.matrix_local)
    lengths: np.ndarray  # (J,)
    _index: dict[str, int] = field(init=False, repr=False)
    _children: list[list[int]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.parents = np.asarray(self.parents, dtype=np.int64)
        self.rest = np.asarray(self.rest, dtype=np.float64)
        self.lengths = np.asarray(self.lengths, dtype=np.float64)
        self._index = {name: i for i, name in enumerate(self.names)}
        self._children = [[] for _ in self.names]
        for i, parent in enumerate(self.parents):
            if parent >= 0:
                self._children[parent].append(i)

    # -- basic queries ---------------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.names)

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def index(self, name: str) -> int:
        return self._index[name]

    def parent(self, name: str) -> str | None:
        p = self.parents[self._index[name]]
        return self.names[p] if p >= 0 else None

    def children(self, name: str) -> list[str]:
        return [self.names[c] for c in self._children[self._index[name]]]

    def ancestors(self, name: str) -> list[str]:
        """Parent first, root last."""
        out = []
        p = self.parents[self._index[name]]
        while p >= 0:
            out.append(self.names[p])
            p = self.parents[p]
        return out

    def depth(self, name: str) -> int:
        """Depth in the whole armature (a root is 0)."""
        return len(self.ancestors(name))

    def roots(self) -> list[str]:
        return [n for n, p in zip(self.names, self.parents) if p < 0]

    def rest_relative(self, name: str) -> np.ndarray:
        """The rest matrix relative to the parent's rest frame (parent_rest^-1 @ rest)."""
        i = self._index[name]
        p = self.parents[i]
        if p < 0:
            return self.rest[i].copy()
        return np.linalg.inv(self.rest[p]) @ self.rest[i]

    def head(self, name: str) -> np.ndarray:
        return self.rest[self._index[name], :3, 3].copy()

    def direction(self, name: str) -> np.ndarray:
        """The rest direction of the bone (its +Y axis) in armature space."""
        return self.rest[self._index[name], :3, 1].copy()

    # -- hierarchy over a joint set --------------------------------------------------------------------------
    def effective_parents(self, joints: list[str] | set[str]) -> dict[str, str | None]:
        """Each joint's nearest ancestor inside `joints`, looking through Rigify's ORG- twins."""
        joint_set = set(joints)
        twin_of: dict[str, str] = {}
        for name in joint_set:
            twin = self._twin(name)
            if twin is not None:
                twin_of.setdefault(twin, name)
        def nearest(start: str, name: str) -> str | None:
            for ancestor in self.ancestors(start):
                if ancestor in joint_set and ancestor != name:
                    return ancestor
                alias = twin_of.get(ancestor)
                if alias is not None and alias != name:
                    return alias
            return None

        out: dict[str, str | None] = {}
        for name in joints:
            twin = self._twin(name)
            found = nearest(twin, name) if twin is not None else None
            out[name] = found if found is not None else nearest(name, name)
        # Twins can point two controls at each other; such joints fall back on the plain hierarchy.
        for name in joints:
            seen = {name}
            p = out[name]
            while p is not None:
                if p in seen:
                    for member in seen:
                        out[member] = next((a for a in self.ancestors(member) if a in joint_set), None)
                    break
                seen.add(p)
                p = out[p]
        return out

    def _twin(self, name: str) -> str | None:
        """The `ORG-` bone that carries a Rigify control's place in the anatomical hierarchy."""
        if is_mechanism(name):
            return None
        candidates = ["ORG-" + name]
        if name in _RIGIFY_TORSO and "ORG-spine" in self._index:
            candidates.insert(0, _RIGIFY_TORSO[name])
        base, dot, suffix = name.partition(".")
        for tag in _CONTROL_SUFFIXES:
            if base.endswith(tag):
                stripped = base[: -len(tag)]
                candidates.append("ORG-" + stripped + (dot + suffix if dot else ""))
        for candidate in candidates:
            if candidate in self._index:
                return candidate
        return None

    def depths(self, joints: list[str] | set[str], root: str | None = None) -> dict[str, int]:
        """Depth of each joint in the tree the joint set forms.

        With no `root`, the topmost joints of the set are depth 0 and depth grows towards the limbs. With a `root`
        joint, depth is the number of steps from it through the tree, up as well as down, so a succession can spread
        from any joint (say a hand) through the whole body.
        """
        parents = self.effective_parents(joints)
        if root is None:
            out: dict[str, int] = {}

            def resolve(n: str) -> int:
                if n not in out:
                    p = parents[n]
                    out[n] = 0 if p is None else resolve(p) + 1
                return out[n]

            for name in joints:
                resolve(name)
            return out
        if root not in parents:
            raise KeyError(f"root joint '{root}' is not among the edited joints")
        neighbours: dict[str, list[str]] = {n: [] for n in parents}
        for child, parent in parents.items():
            if parent is not None:
                neighbours[child].append(parent)
                neighbours[parent].append(child)
        out = {root: 0}
        queue = deque([root])
        while queue:
            n = queue.popleft()
            for m in neighbours[n]:
                if m not in out:
                    out[m] = out[n] + 1
                    queue.append(m)
        far = max(out.values()) + 1
        return {n: out.get(n, far) for n in parents}

    def heights(self, joints: list[str] | set[str]) -> dict[str, int]:
        """Steps from each joint down to the farthest extremity of the set below it (extremities are 0)."""
        parents = self.effective_parents(joints)
        out = {n: 0 for n in parents}
        depth = self.depths(list(parents))
        for name in sorted(parents, key=lambda n: -depth[n]):
            p = parents[name]
            if p is not None:
                out[p] = max(out[p], out[name] + 1)
        return out

    def symmetric_pairs(self) -> list[tuple[str, str]]:
        """(left, right) bone pairs found by name."""
        pairs = []
        for name in self.names:
            if side_of(name) == "L":
                other = mirror_name(name)
                if other is not None and other in self._index:
                    pairs.append((name, other))
        return pairs

    def tree_lines(self, joints: list[str] | None = None) -> list[str]:
        """An indented text tree with depths, for people."""
        joints = list(self.names) if joints is None else list(joints)
        parents = self.effective_parents(joints)
        depth = self.depths(joints)
        kids: dict[str | None, list[str]] = {}
        for n in joints:
            kids.setdefault(parents[n], []).append(n)
        lines: list[str] = []

        def walk(n: str) -> None:
            lines.append(f"{'  ' * depth[n]}{n}  (depth {depth[n]})")
            for k in kids.get(n, []):
                walk(k)

        for r in kids.get(None, []):
            walk(r)
        return lines
