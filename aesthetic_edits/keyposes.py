# SPDX-License-Identifier: GPL-3.0-or-later
"""Finding key poses in dense motion (motion capture, baked actions: a key on every frame), or in any keys when
asked to (Find Key Poses).

A key pose is preferably where the body comes (nearly) to rest or turns: a local minimum of the whole body's speed.
Poses are added where the motion strays farthest from a blend between the poses found so far (a Ramer-Douglas-Peucker
simplification of the pose curve), until the blend follows every joint within the tolerance at every key; poses the
blend does not need are then dropped again. The blend moves each joint along the shortest arc from its rotation at
one key pose to its rotation at the next, with the joint's own timing (which the in-between keys keep): it may speed
up and slow down, but never turns back. The deviation is the rotation angle between the joint and the blend, so "key
poses within 4 degrees" means 4 degrees of rotation. Other channels (root locations, weighted by the character's
size, see `location_weight`) are blended linearly in time. A cut is made at the moment of least motion that strays
most if it strays beyond the tolerance, otherwise where the motion strays most (a breakdown pose), so the tolerance
always holds. The in-between keys are kept: edits move the key poses and carry the detail along.
"""

from __future__ import annotations

import numpy as np

DEFAULT_TOLERANCE = np.radians(4.0)
MAX_TURN = np.radians(90.0)  # no joint turns farther than this between two key poses
_GROUP_VALUES = 2 ** 21  # spans cut together hold at most about this many samples x values (or one span)


def speed_minima(times: np.ndarray, values: np.ndarray, smooth: int = 3) -> np.ndarray:
    """Samples where the whole body's (smoothed) speed has a local minimum: the moments a pose is struck."""
    n = len(times)
    if n <= 2:
        return np.zeros(n, dtype=bool)
    step = np.linalg.norm(np.diff(values, axis=0), axis=1) / np.maximum(np.diff(times), 1e-9)
    speed = np.concatenate([[step[0]], 0.5 * (step[1:] + step[:-1]), [step[-1]]])
    if smooth > 1:
        kernel = np.ones(smooth) / smooth
        speed = np.convolve(np.pad(speed, smooth // 2, mode="edge"), kernel, mode="valid")[:n]
    inner = (speed[1:-1] <= speed[:-2]) & (speed[1:-1] < speed[2:])
    out = np.zeros(n, dtype=bool)
    out[1:-1] = inner
    return out


class PoseCurve:
    """All the given tracks sampled on a shared grid of frames: rotations as unit quaternions (one per joint), the
    other channels as weighted columns. `deviation(a, b)` says how far the samples between a and b stray from the
    blend between them."""

    def __init__(self, tracks: list, grid: np.ndarray, location_weight: float = 1.0) -> None:
        from . import rotations as rot

        self.grid = grid
        quats: dict[int, np.ndarray] = {}
        columns = []
        rotations: dict[str, list] = {}  # rotation mode -> [(track index, values on the grid)]
        for k, track in enumerate(tracks):
            same = len(track.times) == len(grid) and np.array_equal(track.times, grid)
            values = np.asarray(track.values if same else track.value_at(grid), dtype=np.float64)
            if track.dof.is_rotation and track.dof.is_whole_rotation:
                rotations.setdefault(track.dof.rotation_mode, []).append((k, values))
                continue
            scale = location_weight if track.dof.channel in ("location", "scale") else 1.0
            columns += [scale * values[:, c] for c in range(values.shape[1])]
        for mode, found in rotations.items():  # the joints of one rotation mode together (row for row the same)
            q = rot.quat_normalize(rot.quat_from_rotation_mode(np.stack([v for _, v in found], axis=1), mode))
            q = rot.quat_make_continuous(q, axis=0)
            for j, (k, _) in enumerate(found):
                quats[k] = q[:, j]
        n = len(grid)
        self.quats = np.stack([quats[k] for k in sorted(quats)], axis=1) if quats else np.zeros((n, 0, 4))
        self.columns = np.stack(columns, axis=1) if columns else np.zeros((n, 0))

    @property
    def width(self) -> int:
        """Values per sample (four per joint, one per other channel)."""
        return self.quats.shape[1] * 4 + self.columns.shape[1]

    def deviation(self, a: int, b: int) -> np.ndarray:
        """(b - a - 1,) for each sample strictly between a and b: the largest deviation of any joint (radians) or
        weighted channel from the blend between samples a and b."""
        t = self.grid
        w = (t[a + 1:b] - t[a]) / (t[b] - t[a])
        out = np.zeros(len(w))
        if self.columns.shape[1]:
            line = self.columns[a] * (1.0 - w[:, None]) + self.columns[b] * w[:, None]
            out = np.abs(self.columns[a + 1:b] - line).max(axis=1)
        if self.quats.shape[1]:
            out = np.maximum(out, self._rotation_deviation(a, b).max(axis=1))
        return out

    def _rotation_deviation(self, a: int, b: int) -> np.ndarray:
        """(m, joints) radians: the rotation angle between each joint's rotation and the blend at that sample.

        The blend moves each joint along the shortest arc from its rotation at a to its rotation at b, with the
        joint's own timing: it may speed up and slow down but never turns back. At each sample it is as far along
        the arc as the joint has come so far (the nearest point of the arc, or the farthest point reached before, if
        the joint has since turned back)."""
        return self._rotation_deviations(np.array([a]), self.quats[a + 1:b][None], np.ones((1, b - a - 1), bool),
                                         np.array([b]))[0]

    def spans_deviation(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`deviation` of many spans at once: (spans, longest) deviations, padded with -inf after each span's own
        samples, and those samples' indices (padding: the span's last sample)."""
        lengths = b - a - 1
        longest = int(lengths.max()) if len(lengths) else 0
        offset = np.arange(longest)
        inside = offset[None, :] < lengths[:, None]
        rows = np.minimum(a[:, None] + 1 + offset[None, :], np.maximum(b - 1, a + 1)[:, None])
        t = self.grid
        w = (t[rows] - t[a][:, None]) / (t[b] - t[a])[:, None]
        out = np.zeros(rows.shape)
        if self.columns.shape[1]:
            line = self.columns[a][:, None] * (1.0 - w[..., None]) + self.columns[b][:, None] * w[..., None]
            out = np.abs(self.columns[rows] - line).max(axis=2)
        if self.quats.shape[1]:
            out = np.maximum(out, self._rotation_deviations(a, self.quats[rows], inside, b).max(axis=2))
        return np.where(inside, out, -np.inf), rows

    def _rotation_deviations(self, a: np.ndarray, q: np.ndarray, inside: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(spans, m, joints): `_rotation_deviation` of each span a..b, its samples' rotations q (spans, m, joints,
        4); samples outside the span (`inside` false, only after its own) are padding. Sums over the four
        components are written out in numpy's own order (the same bits as `np.sum` over that axis, much faster)."""
        qa, qb = self.quats[a], self.quats[b]  # (S, J, 4)
        qb = np.where(_dot4(qa, qb)[..., None] < 0, -qb, qb)  # the short way round
        cos_arc = _dot4(qa, qb)[..., None]
        ortho = qb - cos_arc * qa
        norm = np.sqrt(_dot4(ortho, ortho))[..., None]
        e2 = np.where(norm > 1e-12, ortho / np.where(norm > 1e-12, norm, 1.0), 0.0)  # (S, J, 4), in the arc's plane
        arc = np.arctan2(norm[..., 0], cos_arc[..., 0])[:, None]  # half the rotation angle from a to b: (S, 1, J)
        qa, e2 = qa[:, None], e2[:, None]
        q = [np.ascontiguousarray(q[..., c]) for c in range(4)]  # (S, m, J) each
        x, y = _dot4(q, qa), _dot4(q, e2)
        facing = np.cos(0.5 * arc) * x + np.sin(0.5 * arc) * y < 0  # q and -q are one rotation: face the arc
        x, y = np.where(facing, -x, x), np.where(facing, -y, y)
        phi = np.where(inside[..., None], np.clip(np.arctan2(y, x), 0.0, arc), -np.inf)
        phi = np.maximum.accumulate(phi, axis=1)  # (padding comes after a span's samples: it changes none of them)
        cos_phi, sin_phi = np.cos(phi), np.sin(phi)
        # The angle between q and the blend (cos phi qa + sin phi e2) as rotations, stable for small angles; q faces
        # the arc (for -q, q - blend and q + blend trade places, to the bit).
        minus, plus = None, None
        for c in range(4):
            blend = cos_phi * qa[..., c] + sin_phi * e2[..., c]
            d, t = q[c] - blend, q[c] + blend
            minus, plus = (d * d, t * t) if c == 0 else (minus + d * d, plus + t * t)
        minus, plus = np.sqrt(minus), np.sqrt(plus)
        return 4.0 * np.arctan2(np.where(facing, plus, minus), np.where(facing, minus, plus))


def _dot4(a, b) -> np.ndarray:
    """The sum over the last axis of four of a * b (a may be a list of its four components), added as np.sum adds
    four values: ((a0 b0 + a1 b1) + a2 b2) + a3 b3."""
    out = None
    for c in range(4):
        term = a[c] * b[..., c] if isinstance(a, list) else a[..., c] * b[..., c]
        out = term if out is None else out + term
    return out


def simplify(curve: PoseCurve, tolerance: float, preferred: np.ndarray | None = None) -> np.ndarray:
    """Indices of the key poses of the curve; the first and last samples are always poses.

    Poses are added until every sample follows the blend between its neighbouring poses within `tolerance`. Each
    cut is made at the `preferred` sample (default: none) that strays most if it strays beyond the tolerance,
    otherwise at the sample that strays most; then `prune` drops the poses the blend does not need.
    """
    n = len(curve.grid)
    if n <= 2:
        return np.arange(n)
    preferred = np.zeros(n, dtype=bool) if preferred is None else preferred

    def cut_group(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        dev, rows = curve.spans_deviation(a, b)
        span = np.arange(len(a))
        worst = np.argmax(dev, axis=1)
        liked = np.where(preferred[rows] & np.isfinite(dev), dev, -1.0)
        best = np.argmax(liked, axis=1)
        k = a + 1 + np.where(liked[span, best] > tolerance, best, worst)
        return np.where(dev[span, worst] <= tolerance, -1, k)

    def cuts(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        out = np.empty(len(a), dtype=np.int64)
        for g in span_groups(b - a - 1, curve.width):
            out[g] = cut_group(a[g], b[g])
        return out

    return prune(curve, divide_all(n, cuts), tolerance, preferred)


def divide_all(n: int, cuts) -> np.ndarray:
    """`divide` with the spans of each round cut together: `cuts(a, b)` (arrays of spans, each at least 2 samples
    long) gives the sample to keep strictly inside each span, or -1. A span's cut depends on its ends alone, so the
    samples kept are those `divide` keeps."""
    keep = np.zeros(n, dtype=bool)
    keep[[0, n - 1]] = True
    a, b = np.array([0]), np.array([n - 1])
    while len(a):
        wide = b - a >= 2
        a, b = a[wide], b[wide]
        if not len(a):
            break
        k = cuts(a, b)
        cut = k >= 0
        a, b, k = a[cut], b[cut], k[cut]
        keep[k] = True
        a, b = np.concatenate([a, k]), np.concatenate([k, b])
    return np.flatnonzero(keep)


def divide(n: int, cut) -> np.ndarray:
    """The samples kept by cutting 0..n-1 in two again and again: `cut(a, b)` names the sample to keep strictly
    between samples a and b (then both halves are cut in turn), or None when the span needs no more. The first and
    last samples are always kept."""
    keep = np.zeros(n, dtype=bool)
    keep[[0, n - 1]] = True
    stack = [(0, n - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        k = cut(a, b)
        if k is None:
            continue
        keep[k] = True
        stack.append((a, k))
        stack.append((k, b))
    return np.flatnonzero(keep)


def span_groups(length: np.ndarray, width: int, limit: int = _GROUP_VALUES, slack: int = 16):
    """Index arrays of spans to lay out together, padded to the longest: spans sorted by length and grouped so the
    padding adds at most a fifth to the work (plus `slack` samples a group), each group holding at most about
    `limit` samples x values (or one span)."""
    order = np.argsort(length, kind="stable")
    sizes = np.maximum(length[order], 1)
    width = max(int(width), 1)
    start, total = 0, 0
    for end in range(len(order)):
        total += int(sizes[end])
        padded = (end - start + 1) * int(sizes[end])
        if end > start and (padded > 1.2 * total + slack or padded * width > limit):
            yield order[start:end]
            start, total = end, int(sizes[end])
    if len(order):
        yield order[start:]


def _max_deviations(curve: PoseCurve, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """`curve.deviation(a, b).max()` of many spans (each with a sample inside) at once."""
    out = np.empty(len(a))
    for g in span_groups(b - a - 1, curve.width):
        out[g] = curve.spans_deviation(a[g], b[g])[0].max(axis=1)
    return out


def prune(curve: PoseCurve, poses: np.ndarray, tolerance: float, preferred: np.ndarray) -> np.ndarray:
    """Drop the poses the blend does not need: a pose goes if the blend from the pose before it to the pose after it
    still follows every joint within the tolerance. Breakdowns (poses away from the moments of least motion) are
    tried first. Each pass scans the poses in order; whether each could go is found for all of them at once, and
    again only for the pose after one that goes (its neighbour changed)."""
    poses = list(poses)
    for keep_preferred in (False, True):
        if len(poses) < 3:
            break
        p = np.asarray(poses)
        ok = [False] * len(poses)
        tried = np.flatnonzero(preferred[p[1:-1]] == keep_preferred) + 1  # the poses this pass may drop
        for i, fits in zip(tried, _max_deviations(curve, p[tried - 1], p[tried + 1]) <= tolerance):
            ok[i] = bool(fits)
        i = 1
        while i < len(poses) - 1:
            if bool(preferred[poses[i]]) == keep_preferred and ok[i]:
                del poses[i]
                del ok[i]
                if i < len(poses) - 1:
                    ok[i] = bool(curve.deviation(poses[i - 1], poses[i + 1]).max() <= tolerance)
            else:
                i += 1
    return np.asarray(poses, dtype=np.int64)


def is_dense(times: np.ndarray, min_keys: int = 12) -> bool:
    """Dense means a key on (nearly) every frame: mocap or a bake, not an animator's poses."""
    if len(times) < min_keys:
        return False
    return float(np.median(np.diff(times))) <= 1.0 + 1e-6


def pose_signal(tracks: list, grid: np.ndarray, location_weight: float = 1.0) -> np.ndarray:
    """All DOFs sampled on a shared frame grid as plain columns (quaternion components doubled, about the angle they
    turn), for the whole body's speed."""
    columns = []
    for track in tracks:
        scale = 1.0
        if track.dof.channel == "rotation_quaternion":
            scale = 2.0
        elif track.dof.channel in ("location", "scale"):
            scale = location_weight
        for c in range(track.size):
            columns.append(scale * np.interp(grid, track.times, track.values[:, c]))
    if not columns:
        return np.zeros((len(grid), 0))
    return np.stack(columns, axis=1)


def find_pose_times(tracks: list, tolerance: float = DEFAULT_TOLERANCE, location_weight: float = 1.0) -> np.ndarray:
    """Frames of the whole body's key poses over the given tracks (candidates: the frames they have keys on)."""
    if not tracks:
        return np.zeros(0)
    grid = np.unique(np.concatenate([t.times for t in tracks]))
    curve = PoseCurve(tracks, grid, location_weight)
    rest = speed_minima(grid, pose_signal(tracks, grid, location_weight).astype(np.float32))
    poses = simplify(curve, tolerance, preferred=rest)
    return grid[split_large_turns(grid, tracks, poses)]


def split_large_turns(grid: np.ndarray, tracks: list, poses: np.ndarray, limit: float = MAX_TURN) -> np.ndarray:
    """Add poses until no joint turns more than `limit` radians between consecutive poses.

    A dancer spinning half a turn between two poses is not one transition: averages and blends between its end
    rotations would take the short way round, the wrong way.
    """
    from . import rotations as rot

    quats = [rot.quat_normalize(np.stack([np.interp(grid, t.times, t.values[:, c]) for c in range(4)], axis=1))
             for t in tracks if t.dof.channel == "rotation_quaternion" and t.size == 4]
    if not quats:
        return poses
    q = np.stack(quats, axis=1)  # (frames, joints, 4)
    poses = np.asarray(poses)
    for _ in range(64):
        a, b = q[poses[:-1]], q[poses[1:]]
        turn = np.linalg.norm(rot.quat_log(rot.quat_mul(rot.quat_inverse(a), b)), axis=-1).max(axis=1)
        too_far = np.flatnonzero((turn > limit) & (np.diff(poses) > 1))
        if len(too_far) == 0:
            break
        poses = np.unique(np.concatenate([poses, (poses[too_far] + poses[too_far + 1]) // 2]))
    return poses


def match_keys(times: np.ndarray, pose_times: np.ndarray, reach: float = 0.5) -> np.ndarray:
    """Indices of the keys nearest each pose time (within `reach` frames), plus the first and last key."""
    if len(times) == 0:
        return np.zeros(0, dtype=np.int64)
    idx = np.clip(np.searchsorted(times, pose_times), 1, len(times) - 1) if len(times) > 1 else np.zeros(
        len(pose_times), dtype=np.int64)
    if len(times) > 1:
        left = idx - 1
        nearer_left = np.abs(times[left] - pose_times) <= np.abs(times[idx] - pose_times)
        idx = np.where(nearer_left, left, idx)
    close = np.abs(times[idx] - pose_times) <= reach
    return np.unique(np.concatenate([[0, len(times) - 1], idx[close]]))


# -- a joint's own turning points (amplitude's averages on dense motion) ------------------------------------------
TURN_FRACTION = 0.75  # a joint turns where it comes back by more than this part of its own range ...
TURN_CAP = np.radians(60.0)  # ... or by more than this: a joint that sweeps far turns at each of its big swings
SWING_TURN = np.radians(150.0)  # no joint turns farther than this between two of its turning points


def joint_distances(path: np.ndarray, rows: np.ndarray, to: int, sphere: bool) -> np.ndarray:
    """(len(rows),) how far the joint at each of `rows` is from where it is at `to`: the rotation angle (radians) for
    unit quaternions, the straight-line distance for other values."""
    if sphere:
        dot = np.abs(path[rows] @ path[to])
        return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))
    return np.linalg.norm(path[rows] - path[to], axis=1)


def _turn_back(path: np.ndarray, a: int, b: int, sphere: bool) -> tuple[float, int]:
    """How far the joint comes back on its way from sample a to sample b: the most it ever loses of the distance it
    had gained from a (or, seen from b, of the distance it had still to go); and the sample it turned at (where that
    distance peaked)."""
    rows = np.arange(a + 1, b)
    best, at = 0.0, -1
    for end, order in ((a, rows), (b, rows[::-1])):
        d = joint_distances(path, order, end, sphere)
        peak = np.maximum.accumulate(d)
        back = peak - d
        k = int(np.argmax(back))
        if back[k] > best:
            best, at = float(back[k]), int(order[int(np.argmax(d[:k + 1]))])
    return best, at


def turning_points(path: np.ndarray, sphere: bool, floor: float = 0.0, fraction: float = TURN_FRACTION,
                   cap: float = TURN_CAP, max_turn: float = SWING_TURN) -> np.ndarray:
    """Indices of the samples where one joint turns back: its own key poses, for inter-pose averages that follow
    the joint's swing and not the whole body's rhythm. The first and last samples are always among them.

    `path` is (n, 4) unit quaternions made continuous (`sphere`) or (n, c) other values. Between two turning points
    the joint moves away from the first and towards the second without coming back by more than `fraction` of its
    own range (the distance between its two samples farthest apart) or by more than `cap`, whichever is less (but
    by `floor` at least). So the far ends of a walk's swings, a bow's dip or an arm's raise are turning points,
    however their path curves on the way, while the smaller returns on the way (a wave of the raised hand, mocap
    noise) are detail that amplitude scales with them. No joint turns more than `max_turn` between two turning
    points (a spin is split where it is half way, so averages never take the short way round the wrong way).
    """
    n = len(path)
    if n <= 2:
        return np.arange(n)
    # Its range: from the first sample to the farthest one, and on from there.
    far = joint_distances(path, np.arange(n), 0, sphere)
    spread = max(float(far.max()), float(joint_distances(path, np.arange(n), int(np.argmax(far)), sphere).max()))
    threshold = max(min(fraction * spread, cap), floor)

    def cut(a: int, b: int) -> int | None:
        back, k = _turn_back(path, a, b, sphere)
        if back <= threshold:
            if not sphere or joint_distances(path, np.array([b]), a, sphere)[0] <= max_turn:
                return None
            rows = np.arange(a + 1, b)  # a spin: split where it is half way
            d = joint_distances(path, rows, a, sphere)
            k = int(rows[int(np.argmin(np.abs(d - 0.5 * d.max())))])
        return k

    return divide(n, cut)
