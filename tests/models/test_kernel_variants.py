"""One compiled variant per kernel, whatever arrays its callers hold.

numba compiles a kernel once per argument type, and an array's writeable flag is part of
its type: a kernel reached with writeable arrays from one caller and read-only ones from
another is compiled, and cached, twice (seconds each on a new checkout). The wrappers
pass every input through :func:`fosplan.core.checks.kernel_input`; these tests feed the
public entry points writeable and read-only arrays in turn and check that the second
kind adds no compiled variant and changes no number.
"""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.core import Trajectory
from fosplan.core.checks import kernel_input, readonly
from fosplan.models.amplitude_inputs import control_features
from fosplan.models.predictor import FOSPredictor, PackageState
from fosplan.planning import joint_path, time_optimal
from fosplan.robot import Robot
from fosplan.testbed import table_one

numba = pytest.importorskip("numba")


def test_kernel_input_is_a_read_only_contiguous_view_without_copy():
    a = np.arange(12.0).reshape(3, 4)
    v = kernel_input(a)
    assert not v.flags.writeable and v.flags.c_contiguous
    assert np.shares_memory(v, a)  # a view, not a copy
    assert a.flags.writeable  # the caller's array is untouched
    a[0, 0] = 5.0
    assert v[0, 0] == 5.0
    frozen = readonly(a)
    assert kernel_input(frozen) is frozen  # already read-only and contiguous
    col = kernel_input(a[:, 1])  # strided: a contiguous copy
    assert col.flags.c_contiguous and not col.flags.writeable
    np.testing.assert_array_equal(col, a[:, 1])
    ints = kernel_input([1, 2, 3], np.int64)
    assert ints.dtype == np.int64 and not ints.flags.writeable


def _counts(kernels):
    return [len(k.signatures) for k in kernels]


def test_writeable_and_read_only_inputs_share_one_compiled_variant():
    from fosplan.core.extrema_kernel import _extrema
    from fosplan.models.fos_kernels import (
        margin_log_fos,
        motion_inputs,
        paper_control,
        swing_equilibrium,
        swing_psi,
    )
    from fosplan.robot.chain_kernel import chain_motion

    robot = Robot()
    if robot._chain is None:
        pytest.skip("the compiled chain does not apply")
    tr = time_optimal(joint_path(robot, "tau1").path, robot.limits).trajectory
    writeable = [np.array(a, copy=True) for a in (tr.t, tr.q, tr.qd, tr.qdd)]
    frozen = [readonly(a) for a in writeable]
    assert all(a.flags.writeable for a in writeable)
    predictor = FOSPredictor.default()
    state = PackageState.from_spec(table_one()["P12"], [0.05, 0.4, -0.02, 0.2])
    kernels = (chain_motion, _extrema, paper_control, motion_inputs, swing_equilibrium,
               swing_psi, margin_log_fos)
    names = [k.py_func.__name__ for k in kernels]

    def run(arrays):
        t, q, qd, qdd = arrays
        kin = robot.tcp_kinematics(q, qd, qdd)
        ext = Trajectory(t, q, qd, qdd).extrema_by_order((0, 1, 2), kernel="numba")
        fos = predictor.predict_joint(state, t, q, qd, qdd).fos
        # the planner's FOS path above and the training path here reach paper_control
        # with arrays of different origins
        tcp = robot.tcp_motion(q, qd, qdd)  # read-only arrays, whatever q holds
        u = control_features(t, tcp)
        by_tcp = predictor.predict_motion(state, t, tcp).fos
        np.testing.assert_array_equal(by_tcp, fos)
        return kin, ext, fos, u

    start = _counts(kernels)  # earlier tests of this process may have compiled some
    first = run(writeable)
    after_first = _counts(kernels)
    assert all(b - a <= 1 for a, b in zip(start, after_first, strict=True)), (
        names, start, after_first)
    second = run(frozen)
    assert _counts(kernels) == after_first, (names, after_first, _counts(kernels))
    for a, b in zip(first[0], second[0], strict=True):
        np.testing.assert_array_equal(a, b)
    for order in (0, 1, 2):
        for a, b in zip(first[1][order], second[1][order], strict=True):
            np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(first[2], second[2])
    np.testing.assert_array_equal(first[3], second[3])
