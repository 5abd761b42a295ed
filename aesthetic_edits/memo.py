# SPDX-License-Identifier: GPL-3.0-or-later
"""A session memo: what an edit derives from keys that do not change, kept while a live edit runs.

A slider drags one parameter (amplitude's factor) many times over the same original keys. Most of what an edit
computes does not depend on that parameter: the inter-pose averages, a joint's turning points, the smooth reference
curve through them, each key's detail about it, the contacts found on the original. Inside `session()` those
results are kept, keyed by the *content* of their inputs (a digest of the arrays' bytes, shapes and dtypes, never
an object's identity), so a result is reused only when every input is bit for bit the same, and an edit's outcome
is exactly what it would be without the memo. Outside a session nothing is kept (one-shot operators and scripts pay
no memory for it).

Kept results are shared: the arrays are made read-only, so a caller that would change one fails loudly instead of
corrupting the next update.
"""

from __future__ import annotations

import hashlib
import weakref
from contextlib import contextmanager

import numpy as np

_store: dict | None = None  # key digest -> result, while a session is open
_SIZES = "sizes"  # the store's entry holding each result's bytes (a str: never a digest)
LIMIT = 4096  # results kept at most (the oldest go first): results of edited keys change every update
LIMIT_BYTES = 256 * 2 ** 20  # and at most this much of their arrays


@contextmanager
def session(store: dict | None = None):
    """Keep derived results in `store` (a new dict if None) while the block runs; a live edit passes the same dict
    to every update. Sessions nest: an inner one uses the outer one's store."""
    global _store
    outer = _store
    if outer is None:
        _store = {} if store is None else store
    try:
        yield
    finally:
        if outer is None:
            _store = None


def active() -> bool:
    return _store is not None


_known: dict[int, tuple] = {}  # id -> (weak reference, digest) of read-only arrays that own their data


def _array_digest(a: np.ndarray) -> bytes:
    h = hashlib.blake2b(digest_size=20)
    _feed_array(h, a)
    return h.digest()


def _feed_array(h, a: np.ndarray) -> None:
    h.update(f"a{a.dtype.str}{a.shape}".encode())
    h.update(a.data if a.flags.c_contiguous else np.ascontiguousarray(a).data)


_PLAIN = frozenset((bool, int, float, str, bytes, type(None)))


_steady: dict | None = None  # inside `steady()`: id -> (array, digest) of arrays digested there


@contextmanager
def steady():
    """A block in which no array is changed: each array's digest is found once there, however many keys it is part
    of (an edit building the keys of its derived results from the same tracks)."""
    global _steady
    outer = _steady
    if outer is None:
        _steady = {}
    try:
        yield
    finally:
        if outer is None:
            _steady = None


def _feed(h, part) -> None:
    kind = type(part)
    if kind is np.ndarray:
        if part.flags.writeable or part.base is not None:
            if _steady is None:
                h.update(_array_digest(part))
                return
            known = _steady.get(id(part))
            if known is None or known[0] is not part:
                known = _steady[id(part)] = (part, _array_digest(part))  # (held: its id stays its own)
            h.update(known[1])
            return
        # A read-only array owning its data (the keys as read) cannot change: its digest is found once.
        known = _known.get(id(part))
        if known is None or known[0]() is not part:
            if len(_known) > 100_000:
                _known.clear()
            known = _known[id(part)] = (weakref.ref(part), _array_digest(part))
        h.update(known[1])
    elif kind is tuple or kind is list:
        h.update(f"t{len(part)}".encode())
        for item in part:
            _feed(h, item)
    elif kind in _PLAIN or isinstance(part, np.generic):
        h.update(f"{kind.__name__}:{part!r};".encode())
    elif isinstance(part, np.ndarray):  # a subclass
        _feed(h, np.asarray(part))
    elif isinstance(part, (tuple, list)):
        _feed(h, tuple(part))
    elif isinstance(part, (bool, int, float, str, bytes)):
        h.update(f"{kind.__name__}:{part!r};".encode())
    else:
        raise TypeError(f"memo keys are arrays and plain values, not {kind.__name__}")


def digest(*parts) -> bytes:
    h = hashlib.blake2b(digest_size=20)
    for part in parts:
        _feed(h, part)
    return h.digest()


def _nbytes(result) -> int:
    if isinstance(result, np.ndarray):
        return result.nbytes
    if isinstance(result, (tuple, list)):
        return sum(_nbytes(item) for item in result)
    if isinstance(result, dict):
        return sum(_nbytes(item) for item in result.values())
    if hasattr(result, "__dict__"):
        return sum(_nbytes(item) for item in vars(result).values())
    return 0


def _frozen(result):
    if isinstance(result, np.ndarray):
        result.flags.writeable = False
    elif isinstance(result, tuple):
        for item in result:
            _frozen(item)
    elif hasattr(result, "__dict__"):
        for item in vars(result).values():
            _frozen(item)
    return result


def key(name: str, *inputs) -> bytes:
    """The key of `name` computed from the inputs (for `get` and `put`)."""
    return digest(name, *inputs)


def get(key: bytes):
    """The result kept under `key`, or None (always None outside a session)."""
    return None if _store is None else _store.get(key)


def put(key: bytes, result):
    """Keep `result` (made read-only) under `key` while the session lasts; returns it."""
    if _store is None:
        return result
    _store[key] = _frozen(result)
    sizes = _store.setdefault(_SIZES, {})
    sizes[key] = _nbytes(result)
    total = sum(sizes.values())
    while len(_store) > LIMIT + 1 or total > LIMIT_BYTES:
        oldest = next(k for k in _store if k != _SIZES)
        if oldest == key:
            break  # the newest result is kept whatever its size: it is about to be used
        del _store[oldest]
        total -= sizes.pop(oldest, 0)
    return result


def cached(name: str, compute, *inputs):
    """compute(), or its kept result when a session is open and `name` was computed from the same inputs."""
    if _store is None:
        return compute()
    k = key(name, *inputs)
    if k in _store:
        return _store[k]
    return put(k, compute())


def cached_many(name: str, items: list, key_of, compute) -> list:
    """`compute(items)` (one result per item), computed for many items at once; in a session only the items without
    a kept result (keyed by `key_of(item)`, a tuple of arrays and plain values) are computed, in one call."""
    if _store is None:
        return list(compute(items))
    keys = [key(name, *key_of(item)) for item in items]
    out = [_store.get(k) for k in keys]
    todo = [i for i, result in enumerate(out) if result is None]
    if todo:
        for i, result in zip(todo, compute([items[i] for i in todo])):
            out[i] = put(keys[i], result)
    return out


def shelf(name: str, *inputs) -> dict:
    """A dict kept for the session under `name` and the inputs (a fresh one outside a session): for results a
    caller fills in as it goes, such as the forward kinematics of the unedited motion, bone by bone."""
    if _store is None:
        return {}
    key = digest("shelf", name, *inputs)
    if key not in _store:
        _store[key] = {}
    return _store[key]
