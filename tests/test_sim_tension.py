# SPDX-License-Identifier: GPL-3.0-or-later
"""Tension to servo gains (pure numpy; the simulate pass builds on it)."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim import tension


def test_range_and_default():
    assert tension.natural_frequency(0.0) == pytest.approx(2.0)
    assert tension.natural_frequency(1.0) == pytest.approx(8.0)
    assert tension.natural_frequency(tension.DEFAULT_TENSION) == pytest.approx(4.0)
    assert tension.natural_frequency(-3) == pytest.approx(2.0) and tension.natural_frequency(7) == pytest.approx(8.0)


@given(t1=st.floats(0, 1), t2=st.floats(0, 1), inertia=st.floats(1e-5, 10))
def test_gains_grow_with_tension_and_scale_with_inertia(t1, t2, inertia):
    lo, hi = sorted((t1, t2))
    kp_lo, kv_lo = tension.servo_gains(lo, inertia)
    kp_hi, kv_hi = tension.servo_gains(hi, inertia)
    assert kp_hi >= kp_lo and kv_hi >= kv_lo
    kp2, kv2 = tension.servo_gains(hi, 2 * inertia)
    assert kp2 == pytest.approx(2 * kp_hi) and kv2 == pytest.approx(2 * kv_hi)
    # Critically damped: kv^2 = 4 I kp.
    assert kv_hi ** 2 == pytest.approx(4 * inertia * kp_hi)


def test_unset_elements_take_the_default():
    np.testing.assert_array_equal(tension.resolved(np.array([np.nan, 0.9, np.nan]), 0.3), [0.3, 0.9, 0.3])
