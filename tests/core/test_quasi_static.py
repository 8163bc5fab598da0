"""The one quasi-static rule: calm for the whole preceding hold, on any frame timing."""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.core.motion import quasi_static_frames


def test_a_frame_counts_once_the_motion_has_been_calm_for_the_hold() -> None:
    t = np.arange(100) / 100.0                        # 100 Hz
    acc = np.zeros((100, 3))
    omega = np.zeros((100, 3))
    acc[30] = [0.0, 0.0, 0.31]                        # one jolt above 0.3 m/s^2
    omega[70:75] = [0.0, 0.61, 0.0]                   # a roll above 0.6 rad/s
    q = quasi_static_frames(t, acc, omega, hold_s=0.25)
    want = np.zeros(100, dtype=bool)
    want[25:30] = True                                # calm since t = 0
    want[56:70] = True                                # calm since frame 31 (0.31 s)
    want[100:] = True                                 # after the roll: 75 + 25 > 99
    np.testing.assert_array_equal(q, want)
    # below the bounds is calm: the same motion scaled just under them
    np.testing.assert_array_equal(
        quasi_static_frames(t, acc * 0.29 / 0.31, omega * 0.59 / 0.61, hold_s=0.25),
        t >= 0.25)


def test_the_hold_is_measured_in_time_not_frames() -> None:
    # irregular frame times (dropped frames): the rule looks at seconds
    t = np.array([0.0, 0.1, 0.12, 0.3, 0.31, 0.5])
    z = np.zeros((6, 3))
    np.testing.assert_array_equal(quasi_static_frames(t, z, z, hold_s=0.3),
                                  t >= 0.3)
    assert quasi_static_frames(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))).shape == (0,)


def test_mismatched_shapes_are_refused() -> None:
    from fosplan.errors import ShapeError
    with pytest.raises(ShapeError, match="linear_acceleration"):
        quasi_static_frames(np.arange(3.0), np.zeros((2, 3)), np.zeros((3, 3)))
