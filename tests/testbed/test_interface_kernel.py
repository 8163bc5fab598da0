"""The compiled loads and interface kernels against the numpy reference.

:mod:`fosplan.testbed.interface_kernel` writes out the content loads (Eq. W1), the edge
curvature (Eq. C1-C3), the cup loads (Eq. W2-W5, V2) and the ratios (Eq. V1, V3, V4)
one frame at a time; only the order of a few sums differs from the numpy reference,
so every array agrees to round-off. The batches mix deformable packages and rigid
boxes, runs that hold and runs that drop (the stress prior at full speed), and are
derated, so every branch of the drop rule sees kernel output.
"""

from __future__ import annotations

import numpy as np
import pytest

from fosplan.errors import ValidationError
from fosplan.testbed import HiddenParameters, VirtualCell, content_loads, simulate_swing
from fosplan.testbed.drop_test import drop_test
from fosplan.testbed.execution import frame_motion, stack_drive
from fosplan.testbed.pendulum import SwingParameters
from fosplan.testbed.swing import kernel_available

pytestmark = pytest.mark.skipif(not kernel_available(), reason="numba not installed")

#: Agreement of kernel and reference. The arithmetic is the same except for the order
#: of sums over 3 components, 4 edges and 6 cups, so the values differ by a few ulps
#: of the largest term (loads of order 10-100 N, ratios of order 1).
ATOL = 1e-10


@pytest.fixture(scope="module")
def batch(robot, specs, move):
    """Pickups (deformable and rigid), trajectories and generators of a mixed batch."""
    cell = VirtualCell(robot, prior="stress")
    picks, trajs = [], []
    for k, (name, tau) in enumerate((("P1", 0.0), ("P5", 0.2), ("P10", 0.45), ("P9", 0.45))):
        # a loose packing (tau 0.45) on the reach at full speed drops (test_cell.py)
        h = HiddenParameters(0.035, np.full(4, tau), 0.3, 0.95)
        p = cell.pickup(specs[name], k, hidden=h)
        picks += [p, cell.rigid_twin(p, 10 + k)]
        trajs += [move("reach"), move("reach_wrist", 1.5)]
    return cell, picks, trajs


def _post_inputs(cell, picks, trajs):
    motions = [frame_motion(cell.robot, tr, 240.0, 0.5) for tr in trajs]
    drive = stack_drive(motions, 240.0)
    params = SwingParameters.from_instances([p.instance for p in picks])
    swing = simulate_swing(params, drive, store_every=5)
    frames = np.array([len(m.t) for m in motions])
    return params, drive, swing, frames


def test_content_loads_kernel_equals_the_reference(batch) -> None:
    cell, picks, trajs = batch
    params, drive, swing, _ = _post_inputs(cell, picks, trajs)
    ref = content_loads(params, drive, swing, kernel="numpy")
    out = content_loads(params, drive, swing, kernel="numba")
    for name in ("com_m", "rod", "force_n", "moment_nm"):
        a, b = getattr(out, name), getattr(ref, name)
        assert a.shape == b.shape and not a.flags.writeable
        np.testing.assert_allclose(a, b, rtol=0, atol=ATOL, err_msg=name)
    assert np.abs(ref.force_n).max() > 10.0  # the packages really load the cups


def test_drop_test_kernel_equals_the_reference(batch) -> None:
    cell, picks, trajs = batch
    params, drive, swing, frames = _post_inputs(cell, picks, trajs)
    loads = content_loads(params, drive, swing, kernel="numpy")
    factors = np.array([cell.suction.draw_factors(np.random.default_rng(k))
                        for k in range(len(picks))])
    instances = [p.instance for p in picks]
    ref = drop_test(cell.suction, instances, loads, factors, frames, swing.dt_s,
                    kernel="numpy")
    out = drop_test(cell.suction, instances, loads, factors, frames, swing.dt_s,
                    kernel="numba")
    np.testing.assert_array_equal(out.first_drop, ref.first_drop)
    assert (ref.first_drop >= 0).any() and (ref.first_drop < 0).any()  # drops and holds
    np.testing.assert_array_equal(out.beyond, ref.beyond)
    pairs = {"curvature": (out.curvature, ref.curvature),
             "demand": (out.demand, ref.demand),
             "nominal_demand": (out.nominal_demand, ref.nominal_demand),
             "held_demand": (out.held_demand, ref.held_demand),
             "cup_ratio": (out.state.cup_ratio, ref.state.cup_ratio),
             "friction_ratio": (out.state.friction_ratio, ref.state.friction_ratio),
             "capacity": (out.state.capacity_n, ref.state.capacity_n),
             "cup_force": (out.cup.cup_force_n, ref.cup.cup_force_n),
             "lip_opening": (out.cup.lip_opening_n, ref.cup.lip_opening_n),
             "erosion": (out.cup.erosion, ref.cup.erosion),
             "tangential": (out.cup.tangential_force_n, ref.cup.tangential_force_n),
             "torsion": (out.cup.torsion_nm, ref.cup.torsion_nm)}
    for name, (a, b) in pairs.items():
        assert a.shape == b.shape, name
        np.testing.assert_allclose(a, b, rtol=0, atol=ATOL, err_msg=name)
    for c in range(len(picks)):
        assert out.drop_cause(c) == ref.drop_cause(c)
    # rigid boxes have straight edges
    assert (out.curvature[1::2] == 0).all()


def test_a_cell_on_kernels_records_what_the_reference_records(batch) -> None:
    _, picks, trajs = batch
    runs = {}
    for kernel in ("numpy", "numba"):
        cell = VirtualCell(prior="stress", kernel=kernel)
        runs[kernel] = cell.run_batch(picks, trajs, 7, derate=True)
    for a, b in zip(runs["numpy"], runs["numba"], strict=True):
        ra, rb = a.recording, b.recording
        assert (ra.dropped, ra.drop_time_s, ra.derating) == (rb.dropped, rb.drop_time_s,
                                                             rb.derating)
        np.testing.assert_allclose(rb.curvature, ra.curvature, rtol=0, atol=1e-9)
        np.testing.assert_allclose(rb.wrench, ra.wrench, rtol=0, atol=1e-9)
        assert a.truth.drop_cause == b.truth.drop_cause
        assert abs(a.truth.margin - b.truth.margin) <= 1e-9
    assert any(e.recording.dropped for e in runs["numpy"])


def test_unknown_kernel_is_refused(batch) -> None:
    cell, picks, trajs = batch
    with pytest.raises(ValidationError, match="kernel = 'fortran'"):
        VirtualCell(kernel="fortran")
    params, drive, swing, _ = _post_inputs(cell, picks[:1], trajs[:1])
    with pytest.raises(ValidationError, match="kernel = 'fortran'"):
        content_loads(params, drive, swing, kernel="fortran")
