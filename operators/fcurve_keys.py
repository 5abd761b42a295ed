# SPDX-License-Identifier: GPL-3.0-or-later
"""Whole F-curves' key arrays, every field in bulk: reading them all, fingerprints, exact copies, the key
selection, key tables for reports, and baked samples (part of the F-curve mapping, `operators/fcurve_adapter.py`)."""

from __future__ import annotations

import hashlib

import numpy as np
from bpy_extras import anim_utils

from . import compat

KEY_FLOATS = ("co", "handle_left", "handle_right")
KEY_INTS = ("interpolation", "easing", "handle_left_type", "handle_right_type")
KEY_EXTRA = (("type", np.int32), ("back", np.float32), ("amplitude", np.float32), ("period", np.float32))
_KEY_FLOATS, _KEY_INTS, _KEY_EXTRA = KEY_FLOATS, KEY_INTS, KEY_EXTRA


_SELECT = ("select_control_point", "select_left_handle", "select_right_handle")


def curve_keys(fc, arrays: list[np.ndarray] | None = None) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Every key array of a curve (as `fingerprint` reads them) and the keys' selection, to put back with
    `set_curve_keys` exactly. `arrays`: the key arrays if just read (by `fingerprint`), only the selection is read."""
    kp = fc.keyframe_points
    selection = []
    for name in _SELECT:
        buf = np.empty(len(kp), dtype=bool)
        kp.foreach_get(name, buf)
        selection.append(buf)
    return (arrays if arrays is not None and len(arrays[0]) == 2 * len(kp) else _all_keys(fc)), selection


def set_selection(fc, selection: list[np.ndarray]) -> bool:
    """Put back the keys' selection read with `curve_keys` (its second part), if the curve has as many keys."""
    kp = fc.keyframe_points
    if any(len(buf) != len(kp) for buf in selection):
        return False
    for name, buf in zip(_SELECT, selection):
        kp.foreach_set(name, buf)
    return True


_NAMES = list(_KEY_FLOATS) + list(_KEY_INTS) + [k for k, _ in _KEY_EXTRA]


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _set_differing(kp, names, arrays, now=None) -> None:
    """foreach_set each named array, skipping those bit-identical to what `now` says the keys hold (each key array
    is independent of the others, so the result is the same to the bit)."""
    for k, (name, buf) in enumerate(zip(names, arrays)):
        if now is None or not _same(buf, now[k]):
            kp.foreach_set(name, buf)


def set_curve_keys(fc, state: tuple[list[np.ndarray], list[np.ndarray]],
                   now: tuple[list[np.ndarray], list[np.ndarray]] | None = None) -> None:
    """Put back keys read with `curve_keys`, to the bit (no `update()`: the arrays are what Blender had). `now`: the
    curve's keys as they are (read with `curve_keys` since its last change), if known: then only the arrays that
    differ are written (each key array is independent of the others, so the result is the same to the bit)."""
    arrays, selection = state
    n = len(arrays[0]) // 2
    kp = fc.keyframe_points
    known = now is not None and len(kp) == n and len(now[0]) == len(arrays) and len(now[1]) == len(selection)
    if len(kp) != n:
        kp.clear()
        kp.add(n)
    _set_differing(kp, _NAMES + list(_SELECT), list(arrays) + list(selection),
                   list(now[0]) + list(now[1]) if known else None)


# -- whole channelbags: fingerprints and exact copies (for the kept originals) ------------------------------------
def channelbag_for_slot(action, slot):
    """The channelbag of `action` for the slot with `slot`'s handle (a copied action keeps its slots' handles),
    else with its identifier, else None."""
    for candidate in action.slots:
        if candidate.handle == slot.handle:
            return anim_utils.action_get_channelbag_for_slot(action, candidate)
    for candidate in action.slots:
        if candidate.identifier == slot.identifier:
            return anim_utils.action_get_channelbag_for_slot(action, candidate)
    return None


def _all_keys(fc) -> list[np.ndarray]:
    kp = fc.keyframe_points
    n = len(kp)
    out = []
    for name, dtype, width in ([(k, np.float32, 2) for k in _KEY_FLOATS] + [(k, np.int32, 1) for k in _KEY_INTS]
                               + [(k, d, 1) for k, d in _KEY_EXTRA]):
        buf = np.empty(width * n, dtype=dtype)
        kp.foreach_get(name, buf)
        out.append(buf)
    return out


_KEEP_BYTES = 64 * 2 ** 20  # at most this many bytes of key arrays kept between an edit's two fingerprints


def fingerprint(cb, keep: dict | None = None, known: dict | None = None, stale=frozenset(), path_of=None) -> str:
    """A digest of every key of every F-curve of a channelbag (paths, indices, every key array, extrapolation),
    read in bulk: equal fingerprints mean the keys are the same to the bit.

    `keep`, if given, is filled with each curve's key arrays, {(data_path, index): arrays}; `known` gives arrays
    read by an earlier call for curves that have not been written since (all but those in `stale`), so they are not
    read again (an edit fingerprints before and after its write: the second pass reads only the written curves).
    At most `_KEEP_BYTES` are kept (about 1.5 M keys), so a huge action does not hold a second copy of its keys.
    `path_of`, if given, maps each curve's data path to the one digested (the keys as they were before bones were
    renamed)."""
    digest = hashlib.blake2b(digest_size=16)
    if cb is None:
        return ""
    kept = 0
    for fc in cb.fcurves:
        n = len(fc.keyframe_points)
        key = (fc.data_path, fc.array_index)
        arrays = known.get(key) if known is not None and key not in stale else None
        if arrays is None or len(arrays[0]) != 2 * n:
            arrays = _all_keys(fc)
        if keep is not None and kept < _KEEP_BYTES:  # bounded: huge actions read again rather than double up
            keep[key] = arrays
            kept += sum(a.nbytes for a in arrays)
        path = fc.data_path if path_of is None else path_of(fc.data_path)
        digest.update(f"{path}\0{fc.array_index}\0{fc.extrapolation}\0{n}\0".encode())
        for buf in arrays:
            digest.update(buf)  # (contiguous: its bytes as they are, no copy)
    return digest.hexdigest()


def copy_channelbag(src, dst, known: dict | None = None) -> None:
    """Make `dst`'s F-curves exactly `src`'s: the same curves (missing ones made, extra ones removed), keys to the
    bit, extrapolation. Curves that are already equal are not rewritten. `known`: dst's key arrays by curve as
    `fingerprint` kept them, read since dst last changed: a curve with as many keys then gets only the arrays that
    differ written (nothing read from it)."""
    wanted = {(f.data_path, f.array_index): f for f in src.fcurves}
    for fc in [f for f in dst.fcurves if (f.data_path, f.array_index) not in wanted]:
        dst.fcurves.remove(fc)
    have = {(f.data_path, f.array_index): f for f in dst.fcurves}
    for key, fc in wanted.items():
        target = have.get(key)
        if target is None:
            target = compat.new_fcurve(dst, fc.data_path, fc.array_index, fc.group.name if fc.group else "")
        if target.extrapolation != fc.extrapolation:
            target.extrapolation = fc.extrapolation
        source = _all_keys(fc)
        n = len(fc.keyframe_points)
        now = (known or {}).get(key)
        if now is not None and len(target.keyframe_points) == n and len(now[0]) == 2 * n:
            _set_differing(target.keyframe_points, _NAMES, source, now)
            continue
        if len(target.keyframe_points) == n and _holds(target, source):
            continue
        _copy_keys(fc, target, source)


def _holds(fc, arrays: list[np.ndarray]) -> bool:
    """Does the curve hold exactly these key arrays (`_all_keys`' order)? Read one array at a time, the co first:
    a curve that differs is usually told by its first."""
    kp = fc.keyframe_points
    fields = [k for k in _KEY_FLOATS] + [k for k in _KEY_INTS] + [k for k, _ in _KEY_EXTRA]
    for name, want in zip(fields, arrays):
        buf = np.empty_like(want)
        kp.foreach_get(name, buf)
        if not np.array_equal(buf.view(np.uint8), want.view(np.uint8)):
            return False
    return True


def _copy_keys(src, dst, arrays: list[np.ndarray]) -> None:
    n = len(src.keyframe_points)
    d = dst.keyframe_points
    d.clear()
    d.add(n)
    names = list(_KEY_FLOATS) + list(_KEY_INTS) + [k for k, _ in _KEY_EXTRA]
    for name, buf in zip(names, arrays):
        d.foreach_set(name, buf)


# -- baked samples (the simulate pass) -------------------------------------------------------------------------
_LINEAR = 1  # KeyframePoint.interpolation enum value of 'LINEAR'


def write_samples(channelbag, data_path: str, frames: list[np.ndarray], values: list[np.ndarray],
                  group_name: str = "") -> None:
    """Make the curves of `data_path` these samples over their frames: curve `c` gets keys at `frames[c]` with
    `values[c]`, linear, handles on the keys; its keys before and after those frames are kept exactly (a bake of
    part of the action leaves the rest), and its F-curve modifiers are removed (the samples are the motion as
    played: a Noise modifier would add its noise a second time). Curves of the path are made if missing, in the
    named group. Bulk foreach_set."""
    names = list(_KEY_FLOATS) + list(_KEY_INTS) + [k for k, _ in _KEY_EXTRA]
    widths = [2] * len(_KEY_FLOATS) + [1] * (len(_KEY_INTS) + len(_KEY_EXTRA))
    have = {f.array_index: f for f in channelbag.fcurves if f.data_path == data_path}
    for c, (f, v) in enumerate(zip(frames, values)):
        fc = have.get(c)
        if fc is None:
            fc = compat.new_fcurve(channelbag, data_path, c, group_name)
        for modifier in list(fc.modifiers):
            fc.modifiers.remove(modifier)
        f = np.asarray(f, dtype=np.float64)
        n = len(f)
        old = _all_keys(fc)
        times = old[0][0::2]
        outside = (times < f[0] - 1e-4) | (times > f[-1] + 1e-4) if n else np.ones(len(times), dtype=bool)
        co = np.empty(2 * n, dtype=np.float32)
        co[0::2] = f
        co[1::2] = v
        fresh = [co, co, co, np.full(n, _LINEAR, np.int32), np.zeros(n, np.int32), np.zeros(n, np.int32),
                 np.zeros(n, np.int32), np.zeros(n, np.int32), np.zeros(n, np.float32), np.zeros(n, np.float32),
                 np.zeros(n, np.float32)]
        before, after = outside & (times < (f[0] if n else np.inf)), outside & (times > (f[-1] if n else -np.inf))
        kp = fc.keyframe_points
        kp.clear()
        kp.add(int(before.sum()) + n + int(after.sum()))
        for name, width, was, new in zip(names, widths, old, fresh):
            if width == 2:
                was = was.reshape(-1, 2)
                joined = np.concatenate([was[before], new.reshape(-1, 2), was[after]]).ravel()
            else:
                joined = np.concatenate([was[before], new, was[after]])
            kp.foreach_set(name, np.ascontiguousarray(joined, dtype=was.dtype))
        fc.update()

def key_table(cb) -> dict[tuple[str, int], np.ndarray]:
    """Every F-curve of a channelbag by (data path, index): each key's every field as `fingerprint` reads them
    (frame, value, handles, interpolation, easing, handle types, ...) as one (keys, fields) float64 array, read in
    bulk; what a batch report compares to count the keys an edit changed."""
    out = {}
    for fc in cb.fcurves:
        n = len(fc.keyframe_points)
        columns = [a.astype(np.float64).reshape(n, -1) for a in _all_keys(fc)]
        out[(fc.data_path, fc.array_index)] = np.hstack(columns) if n else np.empty((0, 0))
    return out
