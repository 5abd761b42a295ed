# SPDX-License-Identifier: GPL-3.0-or-later
"""Pictures of animations without rendering: stick-figure contact sheets and F-curve plots (matplotlib, Agg).

Blender side only (needs ``bpy``); not shipped in the extension.

* ``pose_positions(obj, frames)``: world head/tail of every pose bone per frame (bulk ``foreach_get``).
* ``contact_sheet(obj, actions, frames, path, titles, view=...)``: one row per action, one figure per frame, as in
  Figure 3 of the paper (top row unedited, bottom row edited).
* ``curve_plot(obj, actions, channels, path, labels)``: chosen channels of several actions, one subplot each.
* ``side_by_side_blend(path)``: save the .blend with every action kept (fake users).
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterable, Sequence
from contextlib import contextmanager

import bpy
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.patches import Circle

__all__ = ["VIEWS", "contact_sheet", "curve_plot", "pose_positions", "side_by_side_blend"]

# Camera looking direction (from the camera towards the character). Screen right = dir x Z, screen up = Z
# (orthogonalised). front: Blender's front view (character faces the camera, its left on screen right);
# side: seen from the character's right, facing screen right; three_quarter: from front-right, slightly above.
VIEWS = {
    "front": (0.0, 1.0, 0.0),
    "side": (1.0, 0.0, 0.0),
    "three_quarter": (1.0, 1.3, -0.35),
}


def _frames_list(frames) -> list[float]:
    return [float(f) for f in frames]


def _sample(obj, frames, extra_axes=()):
    """Heads, tails (n_frames, n_bones, 3) in armature space, and for each bone in extra_axes its pose-space
    local Z axis per frame."""
    scene = bpy.context.scene
    pbones = obj.pose.bones
    nb = len(pbones)
    heads = np.empty((len(frames), nb, 3), dtype=np.float64)
    tails = np.empty((len(frames), nb, 3), dtype=np.float64)
    axes = {b: np.empty((len(frames), 3)) for b in extra_axes}
    buf = np.empty(nb * 3, dtype=np.float32)
    saved = (scene.frame_current, scene.frame_subframe)
    try:
        for i, f in enumerate(frames):
            fi = math.floor(f)
            scene.frame_set(int(fi), subframe=float(f - fi))
            pbones.foreach_get("head", buf)
            heads[i] = buf.reshape(nb, 3)
            pbones.foreach_get("tail", buf)
            tails[i] = buf.reshape(nb, 3)
            for b in extra_axes:
                axes[b][i] = pbones[b].matrix.col[2][:3]
    finally:
        scene.frame_set(saved[0], subframe=saved[1])
    return heads, tails, axes


def pose_positions(obj: bpy.types.Object, frames: Iterable[float]) -> dict[str, np.ndarray]:
    """{bone_name: (n_frames, 2, 3)} world-space head [:, 0] and tail [:, 1] of every pose bone at each frame.

    Sets the scene frame (fractional frames allowed) and restores it afterwards."""
    frames = _frames_list(frames)
    heads, tails, _ = _sample(obj, frames)
    return _to_world(obj, heads, tails)


def _to_world(obj, heads, tails):
    names = [pb.name for pb in obj.pose.bones]
    mw = np.array(obj.matrix_world, dtype=np.float64)
    rot, off = mw[:3, :3], mw[:3, 3]
    heads = heads @ rot.T + off
    tails = tails @ rot.T + off
    return {n: np.stack([heads[:, j], tails[:, j]], axis=1) for j, n in enumerate(names)}


@contextmanager
def _assigned(obj, action):
    """Temporarily assign ``action`` (and its first slot) to obj; restore the previous assignment."""
    had_ad = obj.animation_data is not None
    ad = obj.animation_data_create()
    old_action, old_slot = ad.action, ad.action_slot
    try:
        ad.action = action
        if action is not None and len(action.slots):
            slot = next((s for s in action.slots if s.target_id_type == 'OBJECT'), action.slots[0])
            ad.action_slot = slot
        yield
    finally:
        ad.action = old_action
        if old_action is not None and old_slot is not None:
            ad.action_slot = old_slot
        if not had_ad and old_action is None:
            obj.animation_data_clear()


def _camera(view) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    d = np.array(VIEWS[view] if isinstance(view, str) else view, dtype=np.float64)
    d /= np.linalg.norm(d)
    right = np.cross(d, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, d)
    return right, up, d


# Segments of the stick figure: (kind, bone or pair, width in metres, tone)
_LEFT = "#2f6db5"    # character's left limbs
_RIGHT = "#e07b24"   # character's right limbs
_BODY = "#4a4f57"
_HEAD = "#f0d2b4"


def _figure_segments(pos: dict[str, np.ndarray], i: int, face: np.ndarray | None = None):
    """(p0, p1, width_m, color) 3D capsules and (centre, radius, color) discs for frame index i.

    ``face`` is the head's forward direction (world), used to place a nose so the facing reads in every view."""
    def H(b):
        return pos[b][i, 0]

    def T(b):
        return pos[b][i, 1]

    def lerp(b, t):
        return H(b) + t * (T(b) - H(b))
    segs = [
        # torso: pelvis, belly and rib cage capsules, kept below the shoulder line
        (lerp("hips", 0.15), T("hips"), 0.24, _BODY),
        (H("spine"), T("spine"), 0.22, _BODY),
        (H("chest"), lerp("chest", 0.45), 0.27, _BODY),
        (H("thigh.L"), H("thigh.R"), 0.15, _BODY),
        (H("neck"), T("neck"), 0.075, _BODY),
    ]
    for side, color in ((".L", _LEFT), (".R", _RIGHT)):
        segs += [
            (H("shoulder" + side), T("shoulder" + side), 0.10, color),
            (H("upper_arm" + side), T("upper_arm" + side), 0.085, color),
            (H("forearm" + side), T("forearm" + side), 0.07, color),
            (H("hand" + side), T("hand" + side), 0.06, color),
            (H("thigh" + side), T("thigh" + side), 0.13, color),
            (H("shin" + side), T("shin" + side), 0.10, color),
            (H("foot" + side), T("foot" + side), 0.075, color),
            (H("toe" + side), T("toe" + side), 0.06, color),
        ]
    head_c = lerp("head", 0.45)
    discs = [(head_c, 0.105, _HEAD)]
    if face is not None:
        discs.append((head_c + 0.1 * face, 0.024, "#8a5a44"))
    return segs, discs


def contact_sheet(obj: bpy.types.Object, actions: Sequence[bpy.types.Action], frames: Sequence[float], path: str,
                  titles: Sequence[str] | None = None, view: str = "front", width_px: int = 1600,
                  dpi: int = 100) -> str:
    """Stick figures of ``obj`` playing each action at ``frames``: one row per action, one figure per frame,
    a fixed orthographic camera (``view`` in VIEWS or a direction vector), shared scale and ground line, frame
    numbers under each figure. The left limbs are blue, the right limbs orange. Saves a PNG; returns path."""
    actions = list(actions)
    frames = _frames_list(frames)
    titles = list(titles) if titles is not None else [a.name for a in actions]
    right, up, depth = _camera(view)
    scene = bpy.context.scene
    rows, faces = [], []
    mw3 = np.array(obj.matrix_world, dtype=np.float64)[:3, :3]
    for act in actions:
        with _assigned(obj, act):
            heads, tails, axes = _sample(obj, frames, extra_axes=("head",))
        rows.append(_to_world(obj, heads, tails))
        fwd = axes["head"] @ mw3.T
        faces.append(fwd / np.maximum(np.linalg.norm(fwd, axis=1, keepdims=True), 1e-9))
    # projection and shared extents
    allpts = np.concatenate([np.concatenate([p.reshape(-1, 3) for p in r.values()]) for r in rows])
    xs, ys = allpts @ right, allpts @ up
    ground = (np.array([0.0, 0.0, 0.0]) @ up)
    # centre each column on the figures' mean root position so the columns line up
    pad = 0.22
    cell_w = max(1.15, (xs.max() - xs.min()) + 2 * pad)
    x_centre = 0.5 * (xs.max() + xs.min())
    ylo = min(ground - 0.12, ys.min() - pad)
    yhi = ys.max() + pad
    ncols, nrows = len(frames), len(actions)
    title_w = 0.9 if any(titles) else 0.0
    total_w = title_w + ncols * cell_w
    row_h = (yhi - ylo) + 0.25  # room for frame numbers
    fig_w = width_px / dpi
    fig_h = fig_w * (nrows * row_h) / total_w
    fig = plt.figure(figsize=(fig_w, fig_h), dpi=dpi)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(0, total_w)
    ax.set_ylim(-nrows * row_h, 0)
    ax.set_aspect("equal")
    ax.axis("off")
    pts_per_m = fig_w * 72.0 / total_w
    for r, (pos, face, title) in enumerate(zip(rows, faces, titles)):
        y0 = -(r + 1) * row_h + 0.25 - ylo  # row offset: world height ylo sits at the row bottom + label space
        if r % 2 == 1:
            ax.add_patch(plt.Rectangle((0, -(r + 1) * row_h), total_w, row_h, color="#f3f4f6", zorder=0))
        if title:
            ax.text(0.08, y0 + 0.5 * (ylo + yhi), title, ha="left", va="center", fontsize=13, fontweight="bold",
                    rotation=0, color="#222")
        ax.plot([title_w, total_w], [y0 + ground, y0 + ground], color="#888", lw=1.5, zorder=1)
        for c, f in enumerate(frames):
            x0 = title_w + (c + 0.5) * cell_w - x_centre
            segs, heads = _figure_segments(pos, c, face[c])
            items = []
            for p0, p1, w, color in segs:
                items.append((float((p0 + p1) @ depth) * 0.5, "seg", p0, p1, w, color))
            for centre, rad, color in heads:
                items.append((float(centre @ depth), "head", centre, rad, None, color))
            items.sort(key=lambda it: -it[0])  # far first
            for z, (_, kind, a, b, w, color) in enumerate(items):
                if kind == "seg":
                    ax.plot([x0 + a @ right, x0 + b @ right], [y0 + a @ up, y0 + b @ up], color=color,
                            lw=w * pts_per_m, solid_capstyle="round", zorder=2 + z * 0.01)
                else:
                    ax.add_patch(Circle((x0 + a @ right, y0 + a @ up), b, facecolor=color, edgecolor="#6b5544",
                                        lw=1.2 if b > 0.05 else 0.0, zorder=2 + z * 0.01))
            ax.text(title_w + (c + 0.5) * cell_w, -(r + 1) * row_h + 0.1, f"{f:g}", ha="center", va="center",
                    fontsize=11, color="#333")
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=dpi, facecolor="white")
    plt.close(fig)
    scene.frame_set(scene.frame_current)
    return path


def _channelbag(obj, action):
    slot = None
    ad = obj.animation_data
    if ad is not None and ad.action == action:
        slot = ad.action_slot
    if slot is None:
        slot = next((s for s in action.slots if s.target_id_type == 'OBJECT'), None)
    if slot is None or not len(action.layers) or not len(action.layers[0].strips):
        return None
    return action.layers[0].strips[0].channelbag(slot)


def _curve_map(obj, action) -> dict[tuple[str, int], bpy.types.FCurve]:
    cb = _channelbag(obj, action)
    if cb is None:
        return {}
    return {(fc.data_path, fc.array_index): fc for fc in cb.fcurves}


def _key_frames(fcs) -> np.ndarray:
    out = []
    for fc in fcs:
        if fc is None:
            continue
        n = len(fc.keyframe_points)
        buf = np.empty(2 * n, dtype=np.float32)
        fc.keyframe_points.foreach_get("co", buf)
        out.append(buf[0::2])
    return np.unique(np.concatenate(out)) if out else np.empty(0)


_BONE_PATH = re.compile(r'^pose\.bones\["(.+)"\]\.(\w+)$')


def _channel_label(channel) -> tuple[str, str]:
    """(title, short y label)"""
    a, b = channel
    if b == "angle":
        return f"{a}: rotation angle from rest (deg)", f"{a} (deg)"
    m = _BONE_PATH.match(a)
    if m:
        bone, prop = m.groups()
        comp = "wxyz"[int(b)] if prop == "rotation_quaternion" and 0 <= int(b) < 4 else \
            ("xyz"[int(b)] if 0 <= int(b) < 3 else str(b))
        return f'{a}[{b}]', f"{bone} {prop.split('_')[0][:3]}.{comp}"
    return f"{a}[{b}]", f"{a.split('.')[-1]}[{b}]"


def _evaluate_channel(curves, channel, frames):
    a, b = channel
    if b == "angle":
        path = f'pose.bones["{a}"].rotation_quaternion'
        fcs = [curves.get((path, i)) for i in range(4)]
        q = np.empty((len(frames), 4))
        for i, fc in enumerate(fcs):
            default = 1.0 if i == 0 else 0.0
            q[:, i] = [fc.evaluate(f) for f in frames] if fc is not None else default
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        vals = np.degrees(2.0 * np.arccos(np.clip(np.abs(q[:, 0]), 0.0, 1.0)))
        return vals, fcs
    fc = curves.get((a, int(b)))
    if fc is None:
        return None, []
    return np.array([fc.evaluate(f) for f in frames]), [fc]


def curve_plot(obj: bpy.types.Object, actions: Sequence[bpy.types.Action], channels: Sequence[tuple], path: str,
               labels: Sequence[str] | None = None, title: str | None = None, markers: bool = True,
               width_px: int = 1400, dpi: int = 100) -> str:
    """Plot ``channels`` of each action, one subplot per channel, one line per action, keys as dots.

    A channel is ``(bone_name, 'angle')`` (the bone's rotation angle from rest in degrees, from its quaternion
    F-curves evaluated every frame) or ``(data_path, index)`` for one F-curve. ``markers``: draw the first
    action's pose markers as dotted lines. Saves a PNG; returns path."""
    actions = list(actions)
    labels = list(labels) if labels is not None else [a.name for a in actions]
    maps = [_curve_map(obj, a) for a in actions]
    lo, hi = math.inf, -math.inf
    for m in maps:
        for fc in m.values():
            s, e = fc.range()
            lo, hi = min(lo, s), max(hi, e)
    if not math.isfinite(lo):
        lo, hi = 1.0, 2.0
    frames = np.arange(math.floor(lo), math.ceil(hi) + 1, dtype=np.float64)
    n = len(channels)
    fig_w = width_px / dpi
    fig, axes = plt.subplots(n, 1, figsize=(fig_w, max(2.4, 2.3 * n) + 0.4), dpi=dpi, sharex=True, squeeze=False)
    colors = ["#444444", "#d1495b", "#2e86ab", "#66a182", "#edae49", "#7b4b94"]
    styles = ["-", "-", "--", "-.", ":", (0, (5, 1, 1, 1))]
    for ax, ch in zip(axes[:, 0], channels):
        for k, (m, label) in enumerate(zip(maps, labels)):
            vals, fcs = _evaluate_channel(m, ch, frames)
            if vals is None:
                continue
            color = colors[k % len(colors)]
            # Each later line thinner and dashed over the ones before: one that lies on another still shows
            ax.plot(frames, vals, styles[k % len(styles)], color=color, lw=max(3.6 - 0.5 * k, 1.2),
                    alpha=0.9 if k else 0.75, label=label, zorder=2 + k)
            kf = _key_frames(fcs)
            if len(kf):
                kv, _ = _evaluate_channel(m, ch, kf)
                ax.plot(kf, kv, "o", color=color, ms=5, zorder=3)
        ch_title, ch_ylabel = _channel_label(ch)
        ax.set_ylabel(ch_ylabel, fontsize=10)
        ax.set_title(ch_title, fontsize=10, loc="left")
        ax.grid(alpha=0.3)
        if markers and actions and actions[0] is not None:
            for m in actions[0].pose_markers:
                ax.axvline(m.frame, color="#999", lw=0.8, ls=":", zorder=0)
                if ax is axes[-1, 0]:
                    ax.annotate(m.name, (m.frame, 0.0), xycoords=("data", "axes fraction"), xytext=(2, 2),
                                textcoords="offset points", ha="left", va="bottom", fontsize=8, color="#666")
    handles, names = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=min(len(names), 6), fontsize=9, frameon=False)  # off the curves
    axes[-1, 0].set_xlabel("frame")
    if title:
        fig.suptitle(title, fontsize=12)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=dpi, facecolor="white")
    plt.close(fig)
    return path


def side_by_side_blend(path: str, copy: bool = False) -> str:
    """Save the current file to ``path`` keeping every action (fake user on all, so unassigned originals
    survive the save). ``copy=True`` writes a copy and leaves the session's own file path alone. Returns path."""
    for act in bpy.data.actions:
        act.use_fake_user = True
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(path), copy=copy)
    return path
