# SPDX-License-Identifier: GPL-3.0-or-later
"""How many generated examples the property tests run: a few in `make test`, many more in `make soak`.

`make soak` sets AESTHETIC_EDITS_SOAK=1 (and optionally AESTHETIC_EDITS_SOAK_FACTOR); every property test asks
`examples(n)` for its budget, and `@counted` tallies the cases each one really ran, which conftest prints at the end
of a soak run.
"""

from __future__ import annotations

import functools
import os
from collections import Counter

SOAK = os.environ.get("AESTHETIC_EDITS_SOAK", "") not in ("", "0")
FACTOR = int(os.environ.get("AESTHETIC_EDITS_SOAK_FACTOR", "30")) if SOAK else 1

ran: Counter = Counter()


def examples(n: int, soak: int | None = None) -> int:
    """The number of examples for a property test whose everyday budget is `n` (`soak`: its own soak budget)."""
    if not SOAK:
        return n
    return soak if soak is not None else n * FACTOR


def counted(test):
    """Count each generated case a property test runs (goes under @given)."""

    @functools.wraps(test)
    def wrapper(*args, **kwargs):
        ran[test.__name__] += 1
        return test(*args, **kwargs)

    return wrapper
