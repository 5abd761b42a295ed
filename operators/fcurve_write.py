# SPDX-License-Identifier: GPL-3.0-or-later
"""Writing tracks back to their F-curves (part of the F-curve mapping, `operators/fcurve_adapter.py`): only the
tracks an edit changed, only the arrays that changed, in bulk with `foreach_set`; handles `update()` recomputes from
the keys alone are not written, and handles it recomputed needlessly (keys whose neighbourhood did not move) are put
back to the bit."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..aesthetic_edits.tracks import Track
from .action_props import _tension_of_tracks, set_tension_entries, tension_entries
from .fcurve_keys import KEY_EXTRA as _KEY_EXTRA

if TYPE_CHECKING:
    from .fcurve_adapter import Mapping

_FLOAT32_MAX = float(np.finfo(np.float32).max)


def check_writable(tracks) -> None:
    """Refuse (ValueError, nothing written) keys Blender cannot store: NaN, infinite, or beyond float32 (3.4e38) in
    a time, value or handle of any of the tracks."""
    for track in tracks:
        for name in ("times", "values", "handle_left", "handle_right"):
            array = getattr(track, name)
            if not (np.isfinite(array).all() and (np.abs(array) <= _FLOAT32_MAX).all()):
                what = {"times": "key times", "values": "key values", "handle_left": "left handles",
                        "handle_right": "right handles"}[name]
                raise ValueError(f"the edit produced invalid {what} on {track.dof.name} (NaN, infinite or too large "
                                 "for Blender to store); nothing was changed")


def write(mapping: Mapping, *, force: bool = False) -> list[str]:
    """Write back the tracks whose keys changed (all tracks with force). Returns the data paths written.

    Raises ValueError, before writing anything, if a changed track holds keys Blender cannot store."""
    tracks = mapping.representation.tracks
    changes = [track.changed_fields() for track in tracks]
    check_writable([t for t, changed in zip(tracks, changes) if changed])
    written = []
    for track, changed in zip(tracks, changes):
        # A resampled track's keys are not its curves' keys: it is written only when an edit changed it.
        if changed or (force and not track.resampled):
            _write_components(mapping, track, changed)
            written.append(track.dof.data_path)
    _write_tension(mapping)
    return written


def _write_components(mapping: Mapping, track: Track, changed: set[str]) -> None:
    """Write a track's curves (`_write_curve` for each), the key arrays of all its components made at once."""
    path = track.dof.data_path
    keys = [(path, index) for index in track.dof.components]
    fcs = [mapping.curves[key] for key in keys]
    mapping._written.update(keys)
    n = len(track.times)
    if not changed or track.resampled or any(len(fc.keyframe_points) != n for fc in fcs):
        for c, (key, fc) in enumerate(zip(keys, fcs)):
            _write_curve(fc, track, c, changed, bool(changed) and _handles_recomputed(mapping, key, fc, track, c))
        return
    auto = [_handles_recomputed(mapping, key, fc, track, c) for c, (key, fc) in enumerate(zip(keys, fcs))]
    new: dict[str, np.ndarray] = {}  # name -> (components, n, ...) arrays, each component's rows contiguous
    for name, fields in _FIELD_OF.items():
        if name in track.unread or not changed.intersection(fields):
            continue
        if name == "co":
            co = np.empty((len(fcs), n, 2), dtype=np.float32)
            co[:, :, 0] = track.times
            co[:, :, 1] = track.values.T
            new[name] = co
        elif name in ("handle_left", "handle_right"):
            if all(auto):
                continue  # update() below computes them from the keys alone, whatever was written
            new[name] = np.ascontiguousarray(getattr(track, name).transpose(1, 0, 2), dtype=np.float32)
        else:
            new[name] = np.ascontiguousarray(getattr(track, name).T, dtype=np.int32)
    for c, fc in enumerate(fcs):
        kp = fc.keyframe_points
        for name, arrays in new.items():
            if not (auto[c] and name in ("handle_left", "handle_right")):
                kp.foreach_set(name, arrays[c].ravel())
        fc.update()
    if "co" in new:
        _restore_untouched_handles_of(fcs, track, new, _as_read(mapping, track))


def _as_read(mapping: Mapping, track: Track) -> dict[str, np.ndarray]:
    """The track's co and handles as read (its `_original`), as Blender stores them: (components, n, 2) float32,
    made once per mapping (a live edit writes the same tracks again and again)."""
    kept = mapping._as_read.get(track.dof.data_path)
    if kept is not None and kept[0] is track._original:
        return kept[1]
    o_times, o_values, o_hl, o_hr = track._original[:4]
    co = np.empty((o_values.shape[1], len(o_times), 2), dtype=np.float32)
    co[:, :, 0] = o_times
    co[:, :, 1] = o_values.T
    arrays = {"co": co, "handle_left": np.ascontiguousarray(o_hl.transpose(1, 0, 2), dtype=np.float32),
              "handle_right": np.ascontiguousarray(o_hr.transpose(1, 0, 2), dtype=np.float32)}
    mapping._as_read[track.dof.data_path] = (track._original, arrays)
    return arrays


def _restore_untouched_handles_of(fcs: list, track: Track, new: dict, as_read: dict) -> None:
    """`_restore_untouched_handles` for all of a track's components at once."""
    same = np.all(new["co"] == as_read["co"], axis=2)
    steady = same.copy()
    steady[:, 1:] &= same[:, :-1]
    steady[:, :-1] &= same[:, 1:]
    if not steady.any():
        return
    for name in ("handle_left", "handle_right"):
        old = as_read[name]
        wrote = new[name] if name in new else np.ascontiguousarray(getattr(track, name).transpose(1, 0, 2),
                                                                   dtype=np.float32)
        keep = steady & np.all(wrote == old, axis=2)
        for c in np.flatnonzero(keep.any(axis=1)):
            kp = fcs[c].keyframe_points
            now = np.empty(2 * len(keep[c]), dtype=np.float32)
            kp.foreach_get(name, now)
            now = now.reshape(-1, 2)
            now[keep[c]] = old[c][keep[c]]
            kp.foreach_set(name, now.ravel())


_FIELD_OF = {"co": ("times", "values"), "handle_left": ("handle_left",), "handle_right": ("handle_right",),
             "interpolation": ("interpolation",), "easing": ("easing",), "handle_left_type": ("handle_left_type",),
             "handle_right_type": ("handle_right_type",)}


def _write_curve(fc, track: Track, c: int, changed: set[str], auto_handles: bool = False) -> None:
    """Write one component's keys: only the arrays that changed (all of them, verbatim, when nothing did and the
    write is forced), then `update()` if keys moved, then put back handles `update()` needlessly recomputed."""
    kp = fc.keyframe_points
    n_old, n = len(kp), len(track.times)
    resized = n != n_old or track.resampled
    verbatim = not changed
    if resized:
        extra = {}
        for name, dtype in _KEY_EXTRA + tuple((f, np.int32) for f in track.unread):
            buf = np.empty(n_old, dtype=dtype)
            kp.foreach_get(name, buf)
            src = np.clip(track.source, 0, max(n_old - 1, 0))
            extra[name] = np.where(track.source >= 0, buf[src], buf[0] if n_old else 0).astype(dtype)
        if n > n_old:
            kp.add(n - n_old)
        elif n < n_old:  # every array is rewritten below, so start from n blank keys
            kp.clear()
            kp.add(n)
        for name, values in extra.items():
            kp.foreach_set(name, values)
    new = {}
    skip_handles = not verbatim and auto_handles
    for name, fields in _FIELD_OF.items():
        if name in track.unread or not (verbatim or resized or changed & set(fields)):
            continue
        if skip_handles and name in ("handle_left", "handle_right"):
            continue  # update() below computes them from the keys alone, whatever was written
        if name == "co":
            new[name] = np.stack([track.times, track.values[:, c]], axis=1).astype(np.float32)
        elif name in ("handle_left", "handle_right"):
            new[name] = getattr(track, name)[:, c].astype(np.float32)
        else:
            new[name] = np.ascontiguousarray(getattr(track, name)[:, c], dtype=np.int32)
        kp.foreach_set(name, new[name].ravel())
    if verbatim:
        return
    fc.update()
    if not resized and "co" in new:
        _restore_untouched_handles(kp, track, c, new)


_RECOMPUTED_HANDLES = np.zeros(8, dtype=bool)
_RECOMPUTED_HANDLES[[1, 2, 4]] = True  # AUTO, VECTOR, AUTO_CLAMPED (their foreach values)


def _handles_recomputed(mapping: Mapping, key: tuple[str, int], fc, track: Track, c: int) -> bool:
    """Are all of this curve's handles ones `update()` computes from the keys' co alone (auto, auto clamped or
    vector on both sides)? Then writing them before `update()` changes no bit of the result. The handle types are
    read once per mapping when the read left them out (writes keep them: new keys take their source key's types)."""
    if "handle_left_type" not in track.unread and "handle_right_type" not in track.unread:
        return bool(_RECOMPUTED_HANDLES[np.clip(track.handle_left_type[:, c], 0, 7)].all()
                    and _RECOMPUTED_HANDLES[np.clip(track.handle_right_type[:, c], 0, 7)].all())
    known = mapping._auto_handles.get(key)
    if known is None:
        kp = fc.keyframe_points
        buf = np.empty(len(kp), dtype=np.int32)
        known = True
        for name in ("handle_left_type", "handle_right_type"):
            kp.foreach_get(name, buf)
            known = known and bool(_RECOMPUTED_HANDLES[np.clip(buf, 0, 7)].all())
        mapping._auto_handles[key] = known
    return known


def _restore_untouched_handles(kp, track: Track, c: int, new: dict) -> None:
    """`update()` recomputes every auto handle (with float noise); put back the bits of handles the edit did not
    change on keys whose neighbourhood did not move, so an edit changes only what it edits."""
    o_times, o_values, o_hl, o_hr = track._original[:4]
    old_co = np.stack([o_times, o_values[:, c]], axis=1).astype(np.float32)
    same = np.all(new["co"] == old_co, axis=1)
    steady = same.copy()
    steady[1:] &= same[:-1]
    steady[:-1] &= same[1:]
    if not steady.any():
        return
    for name, original in (("handle_left", o_hl), ("handle_right", o_hr)):
        old = original[:, c].astype(np.float32)
        wrote = new[name] if name in new else getattr(track, name)[:, c].astype(np.float32)
        keep = steady & np.all(wrote == old, axis=1)
        if not keep.any():
            continue
        now = np.empty(2 * len(keep), dtype=np.float32)
        kp.foreach_get(name, now)
        now = now.reshape(-1, 2)
        now[keep] = old[keep]
        kp.foreach_set(name, now.ravel())


def write_track(mapping: Mapping, track: Track, fields: set[str]) -> None:
    """Write one track's curves: the named key arrays (`Track._FIELDS` names) from the track, as `write` does for
    the arrays an edit changed. A live edit names also the arrays its previous update wrote, so they go back to
    what the track holds now (see operators/live.py)."""
    _write_components(mapping, track, set(fields))


def write_tension(mapping: Mapping) -> None:
    """Store the tracks' tension if it changed since it was read or last stored (see `write`)."""
    _write_tension(mapping)


def _write_tension(mapping: Mapping) -> None:
    """Store the tension again when its values or the frames of its keys changed (a succession moves them)."""
    now = _tension_of_tracks(mapping.representation.tracks)
    if now == mapping._tension_read:
        return
    read = {t.dof.data_path for t in mapping.representation.tracks}
    kept = {path: entry for path, entry in tension_entries(mapping.action, mapping.slot).items()
            if path not in read}  # curves left out of this read (locked, muted, other bones) keep what they had
    set_tension_entries(mapping.action, mapping.slot, {**kept, **now})
    mapping._tension_read = now
