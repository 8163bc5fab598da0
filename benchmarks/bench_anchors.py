"""Anchors of ``make bench``: each fosplan hot path against an independent tool, one run.

Three pairs, each timed in the same process one after the other, so that their ratio
holds on a shared machine even when the absolute times do not:

1. **Swing: testbed vs MuJoCo.** The testbed's two-axis pendulum (Eq. S1-S5 of
   ``docs/testbed.md``) is rebuilt as an MJCF model (:func:`swing_mjcf`): the content is
   one rigid body (mass m, principal inertia I about its centre, centre at L along the
   rod) on two hinges at the pivot p0 of the tool, the first about tool y (angle a),
   the second about the rotated -x (angle b), so that its rotation is
   ``Ry(a) Rx(-b)`` and its rod ``u = (sin a cos b, sin b, cos a cos b)`` (Eq. S1),
   with the springs k and dampers c of the swing on the hinges. Before any timing the
   two engines are checked against each other on a free swing and on a driven one
   (:func:`agreement`); then B pendulums of the cell are integrated over 2-s drives by
   the compiled kernel and by MuJoCo (one ``MjData`` per experiment).

   The drive: the tool sits on a carriage (three slides) and a wrist (hinges about z,
   y, x) whose joints carry a huge armature ``A`` and a spring ``A ν²``. Each of these
   joints then oscillates freely, ``q(t) = Q cos(ν t)``, and the pendulum's reaction
   moves it by a fraction ``m / A`` (1e-10 here) of that: the base follows a known
   smooth 6-DOF motion while MuJoCo integrates the whole system with its own ``mj_step``
   (no callback, no actuator lag, no soft constraint). :func:`base_drive` evaluates the
   same motion analytically for the testbed's :class:`~fosplan.testbed.swing.ToolDrive`.
2. **FOS prediction vs a bare scikit-learn GPR.** The embedded predictor on a 200-sample
   trajectory (4 edges) against ``GaussianProcessRegressor.predict`` with Model 3's
   kernel on as many random training points as the embedded model holds, at 800 query
   points.
3. **Planning vs a bare TOPP-RA solve.** :func:`fosplan.planning.plan` against toppra's
   ``TOPPRA(...).compute_trajectory`` with the same joint limits, grid and path; and
   the TOPP-RA solve alone, fosplan's compiled reachability kernel against toppra's
   Seidel solver on the same constraint objects (with the largest difference of the
   path velocities).

Run through ``benchmarks/run.py`` (``--only anchors``); :func:`section` writes the
Markdown section of ``benchmarks/results.md``.
"""

from __future__ import annotations

import copy
import logging
import statistics
import time
from dataclasses import dataclass, field

import numpy as np

from fosplan.core.constants import GRAVITY_BASE, GRAVITY_M_S2
from fosplan.testbed.swing import SwingParameters, ToolDrive, simulate_swing

logger = logging.getLogger(__name__)

#: run.py writes these rows as their own section of results.md.
SECTION_TITLE = "Anchors: fosplan against independent tools, measured in one run"
SECTION_TEXT = """
`benchmarks/bench_anchors.py`, one process, `OMP_NUM_THREADS=1`, every pair timed one
after the other. `ratio_to_*` is the median of the row over the median of its anchor
(below 1: fosplan is faster). Swing agreement: MuJoCo's RK4 at 2.4 kHz against the
testbed's RK4 at the same step (the equations) and against the cell's midpoint rule at
1.2 kHz with the drive sampled at 240 Hz (equations plus the cell's integrator); the
check pendulum starts at (a, b) = (0.3, -0.2) rad; its time column is the check's own
run time. The MuJoCo model of the driven swing has 8 joints (6 of the base, see the
module docstring); the tool-fixed row (2 joints) is MuJoCo's cost floor for this
pendulum. FOS: the chain row includes the TCP motion of the 200 samples; the GPR rows
predict the same 800 points with the same kernel and training-set size. Planning:
`plan()` keeps a path's time-optimal timing while the path object lives ("path seen",
the cell's case); "new path object" runs TOPP-RA every call.
"""

#: Step of the reference integrations (MuJoCo RK4 and testbed RK4), s.
REFERENCE_DT_S = 1.0 / 2400.0
#: The cell's integrator: 240 Hz MoCap frames, 5 midpoint steps each (1.2 kHz).
CELL_RATE_HZ = 240.0
CELL_SUBSTEPS = 5
#: Armature of the base joints, kg (slides) or kg·m^2 (hinges): 1e10 times the content.
BASE_ARMATURE = 1e10
#: Length of an agreement run, s.
AGREEMENT_S = 6.0
#: Length of a timed transport, s, and the number of experiments per timed batch.
TRANSPORT_S = 2.0
BATCH = 64


# --------------------------------------------------------------------------- the model


@dataclass(frozen=True)
class BaseMotion:
    """A smooth 6-DOF tool motion: every base joint oscillates as ``Q cos(ν t)``.

    Parameters
    ----------
    translation_m : tuple of 3 float
        Amplitudes of the carriage along world x, y, z, m.
    translation_rad_s : tuple of 3 float
        Their angular frequencies ν, rad/s (> 0).
    rotation_rad : tuple of 3 float
        Amplitudes of the wrist angles about z, then y, then x (intrinsic), rad.
    rotation_rad_s : tuple of 3 float
        Their angular frequencies, rad/s (> 0).
    tool_offset_m : tuple of 3 float
        TCP origin in the wrist frame, m.
    """

    translation_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    translation_rad_s: tuple[float, float, float] = (1.0, 1.0, 1.0)
    rotation_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation_rad_s: tuple[float, float, float] = (1.0, 1.0, 1.0)
    tool_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    amplitudes: np.ndarray = field(init=False, repr=False)
    frequencies: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitudes",
                           np.array([*self.translation_m, *self.rotation_rad], dtype=float))
        object.__setattr__(self, "frequencies",
                           np.array([*self.translation_rad_s, *self.rotation_rad_s], dtype=float))
        if (self.frequencies <= 0).any():
            raise ValueError(f"frequencies {self.frequencies.tolist()} rad/s must be > 0")


#: The driven check and the timed transports: 0.15-0.25 m sweeps, 0.2-0.4 rad turns.
TRANSPORT = BaseMotion(translation_m=(0.25, 0.2, 0.15), translation_rad_s=(3.1, 4.3, 5.2),
                       rotation_rad=(0.4, 0.3, 0.2), rotation_rad_s=(2.9, 3.7, 4.9),
                       tool_offset_m=(0.02, -0.03, -0.12))


def axis_rotation(axis: int, angle: np.ndarray) -> np.ndarray:
    """Rotations about a coordinate axis, shape (..., 3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros((*np.shape(angle), 3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    out[..., axis, axis] = 1.0
    out[..., i, i] = c
    out[..., j, j] = c
    out[..., i, j] = -s
    out[..., j, i] = s
    return out


#: The tool frame relative to the wrist: z down (out of the suction face, towards the
#: package), as the cell's TCP hangs over a table.
TOOL_FLIP = axis_rotation(0, np.pi)


def base_drive(motion: BaseMotion | None, t: np.ndarray) -> dict[str, np.ndarray]:
    """Tool pose and motion in the world frame at times ``t`` (analytic, exact).

    With the wrist rotation ``R_w = Rz(θ1) Ry(θ2) Rx(θ3)``, the tool rotation is
    ``R_w R_flip`` and the TCP sits at ``c + R_w d``; the angular velocity is
    ``θ1' e_z + θ2' Rz e_y + θ3' Rz Ry e_x`` and its derivative follows term by term.

    Parameters
    ----------
    motion : BaseMotion or None
        None: the tool at rest, level.
    t : ndarray, shape (K,)
        Times, s.

    Returns
    -------
    dict
        ``rotation`` (K, 3, 3); ``acceleration``, ``angular_velocity`` and
        ``angular_acceleration`` (K, 3), m/s^2, rad/s, rad/s^2, all in world axes.
    """
    t = np.asarray(t, dtype=float)
    k = t.shape[0]
    if motion is None:
        z = np.zeros((k, 3))
        return {"rotation": np.broadcast_to(TOOL_FLIP, (k, 3, 3)).copy(), "acceleration": z,
                "angular_velocity": z, "angular_acceleration": z}
    amp, nu = motion.amplitudes, motion.frequencies
    ph = np.outer(t, nu)
    q, qd, qdd = amp * np.cos(ph), -amp * nu * np.sin(ph), -amp * nu**2 * np.cos(ph)
    rz, ry, rx = (axis_rotation(j, q[:, 3 + i]) for i, j in enumerate((2, 1, 0)))
    rzy = rz @ ry
    rw = rzy @ rx
    e = np.eye(3)
    a1 = np.broadcast_to(e[2], (k, 3))
    a2 = rz @ e[1]
    a3 = rzy @ e[0]
    w1 = qd[:, 3:4] * a1
    w12 = w1 + qd[:, 4:5] * a2
    w = w12 + qd[:, 5:6] * a3
    alpha = (qdd[:, 3:4] * a1 + qdd[:, 4:5] * a2 + qd[:, 4:5] * np.cross(w1, a2)
             + qdd[:, 5:6] * a3 + qd[:, 5:6] * np.cross(w12, a3))
    arm = rw @ np.asarray(motion.tool_offset_m)
    acc = qdd[:, :3] + np.cross(alpha, arm) + np.cross(w, np.cross(w, arm))
    return {"rotation": rw @ TOOL_FLIP, "acceleration": acc, "angular_velocity": w,
            "angular_acceleration": alpha}


def tool_drive(motion: BaseMotion | None, duration_s: float, rate_hz: float) -> ToolDrive:
    """The testbed's drive of one experiment: :func:`base_drive` sampled at ``rate_hz``."""
    t = np.arange(round(duration_s * rate_hz) + 1) / rate_hz
    d = base_drive(motion, t)
    return ToolDrive.from_rotations(rate_hz, d["rotation"][None], d["acceleration"][None],
                                    d["angular_velocity"][None],
                                    d["angular_acceleration"][None], np.array(GRAVITY_BASE))


def swing_mjcf(p: SwingParameters, i: int, *, motion: BaseMotion | None, dt_s: float,
               integrator: str = "RK4") -> str:
    """MJCF of experiment ``i``'s pendulum, on a fixed tool or on the oscillating base.

    Parameters
    ----------
    p : SwingParameters
        The batch; experiment ``i`` is built.
    motion : BaseMotion or None
        None: the tool is welded to the world, level (a free swing). Otherwise the tool
        rides on three slides and three hinges that oscillate as ``motion`` prescribes.
    dt_s : float
        MuJoCo's timestep, s.
    integrator : str, default "RK4"
        MuJoCo's integrator ("RK4", "Euler", "implicitfast").

    Returns
    -------
    str
        The model; its last two joints are the swing angles a and b.
    """
    m, length = float(p.mass_kg[i]), float(p.length_m[i])
    ix, iy, iz = (float(v) for v in p.inertia_kgm2[i])
    kx, ky = (float(v) for v in p.stiffness_nm_rad[i])
    cx, cy = (float(v) for v in p.damping_nms_rad[i])
    px, py, pz = (float(v) for v in p.pivot_m[i])
    content = f"""
          <body name="content" pos="{px!r} {py!r} {pz!r}">
            <joint name="a" type="hinge" axis="0 1 0" stiffness="{kx!r}" damping="{cx!r}"/>
            <joint name="b" type="hinge" axis="-1 0 0" stiffness="{ky!r}" damping="{cy!r}"/>
            <inertial pos="0 0 {length!r}" mass="{m!r}" diaginertia="{ix!r} {iy!r} {iz!r}"/>
          </body>"""
    if motion is None:
        tree = f'<body name="tool" quat="0 1 0 0">{content}</body>'
    else:
        joints = []
        for j, (name, kind, axis) in enumerate(
                [("x", "slide", "1 0 0"), ("y", "slide", "0 1 0"), ("z", "slide", "0 0 1"),
                 ("rz", "hinge", "0 0 1"), ("ry", "hinge", "0 1 0"), ("rx", "hinge", "1 0 0")]):
            k = float(BASE_ARMATURE * motion.frequencies[j] ** 2)
            joints.append(f'<joint name="{name}" type="{kind}" axis="{axis}" '
                          f'armature="{BASE_ARMATURE!r}" stiffness="{k!r}"/>')
        ox, oy, oz = motion.tool_offset_m
        # MuJoCo wants a mass on every moving body; 1 kg against the armature of 1e10
        # moves the base by 1e-10 of its motion, and the swing only sees that motion.
        unit = '<inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>'
        tree = (f'<body name="carriage">{unit}{"".join(joints[:3])}'
                f'<body name="wrist">{unit}{"".join(joints[3:])}'
                f'<body name="tool" pos="{ox!r} {oy!r} {oz!r}" quat="0 1 0 0">{content}'
                "</body></body></body>")
    return (f'<mujoco model="swing"><option timestep="{dt_s!r}" integrator="{integrator}" '
            f'gravity="0 0 {-GRAVITY_M_S2!r}"/><worldbody>{tree}</worldbody></mujoco>')


def mujoco_state(model, motion: BaseMotion | None, a0: float, b0: float):
    """A fresh ``MjData`` of ``model``: the base at its start (at rest), the swing at (a0, b0)."""
    import mujoco

    data = mujoco.MjData(model)
    if motion is not None:
        data.qpos[:6] = motion.amplitudes   # q = Q cos(0), q' = 0
    data.qpos[-2:] = a0, b0
    mujoco.mj_forward(model, data)
    return data


def mujoco_swing(p: SwingParameters, i: int, motion: BaseMotion | None, initial: np.ndarray,
                 duration_s: float, dt_s: float, every: int) -> np.ndarray:
    """Swing angles (a, b) of experiment ``i`` integrated by MuJoCo, every ``every`` steps.

    Returns
    -------
    ndarray, shape (N, 2)
        rad, from t = 0 to ``duration_s`` in steps of ``every * dt_s``.
    """
    import mujoco

    model = mujoco.MjModel.from_xml_string(swing_mjcf(p, i, motion=motion, dt_s=dt_s))
    data = mujoco_state(model, motion, float(initial[0]), float(initial[1]))
    data.qvel[-2:] = initial[2], initial[3]
    n = round(duration_s / (dt_s * every))
    out = np.empty((n + 1, 2))
    out[0] = data.qpos[-2:]
    for s in range(n):
        mujoco.mj_step(model, data, nstep=every)
        out[s + 1] = data.qpos[-2:]
    return out


def check_pendulum() -> SwingParameters:
    """A pendulum of the cell's size with every term of Eq. S2-S5 at work.

    Off-axis pivot (so that ω×(ω×p0) and α×p0 act), three distinct inertias (gyroscopic
    terms), unequal springs and dampers, and a damping ratio of about 0.05 so that the
    swing lasts the whole run.
    """
    return SwingParameters(
        mass_kg=np.array([1.3]), pivot_m=np.array([[0.012, -0.018, -0.01]]),
        length_m=np.array([0.05]), inertia_kgm2=np.array([[0.0026, 0.0041, 0.0058]]),
        stiffness_nm_rad=np.array([[0.55, 0.68]]), damping_nms_rad=np.array([[0.01, 0.012]]),
        locked=np.array([False]))


@dataclass(frozen=True)
class Agreement:
    """Largest |Δa|, |Δb| between MuJoCo (RK4 at 2.4 kHz) and the testbed, rad.

    ``reference``: the testbed with RK4 at the same step (the equations compared);
    ``cell``: the testbed as the cell runs it (midpoint rule at 1.2 kHz, drive sampled at
    240 Hz), compared at the 240 Hz frames (the equations plus the cell's integrator).
    """

    case: str
    reference_rad: float
    cell_rad: float
    amplitude_rad: float


def agreement(motion: BaseMotion | None, *, duration_s: float = AGREEMENT_S,
              initial: tuple[float, float, float, float] = (0.3, -0.2, 0.0, 0.0),
              params: SwingParameters | None = None) -> Agreement:
    """Integrate one swing with both engines and compare the angles (see :class:`Agreement`)."""
    p = check_pendulum() if params is None else params
    s0 = np.array([initial])
    ref_every = round(1.0 / (CELL_RATE_HZ * REFERENCE_DT_S))          # 10 steps a frame
    mj = mujoco_swing(p, 0, motion, s0[0], duration_s, REFERENCE_DT_S, ref_every)
    fine = tool_drive(motion, duration_s, 1.0 / REFERENCE_DT_S)
    ref = simulate_swing(p, fine, substeps=1, initial=s0, method="rk4", kernel="numpy",
                         store_every=ref_every).angle[0]
    cell = simulate_swing(p, tool_drive(motion, duration_s, CELL_RATE_HZ),
                          substeps=CELL_SUBSTEPS, initial=s0, store_every=CELL_SUBSTEPS,
                          kernel="auto").angle[0]
    case = "free swing" if motion is None else "driven swing"
    return Agreement(case, float(np.abs(ref - mj).max()), float(np.abs(cell - mj).max()),
                     float(np.abs(mj).max()))


# --------------------------------------------------------------------------- timings


def _ratio(slow: list[float], fast: list[float]) -> float:
    return statistics.median(slow) / statistics.median(fast)


def _cell_pendulums(n: int) -> SwingParameters:
    from fosplan.robot import Robot
    from fosplan.testbed import VirtualCell, table_one

    cell = VirtualCell(Robot())
    specs = list(table_one().values())
    rng = np.random.default_rng(0)
    return SwingParameters.from_instances(
        [cell.pickup(specs[i % len(specs)], rng).instance for i in range(n)])


def swing_rows(repeats: int) -> list[dict[str, object]]:
    """Agreement rows, then the testbed kernel against MuJoCo on B 2-s transports."""
    import mujoco
    from timing import row, time_call  # benchmarks/timing.py

    rows: list[dict[str, object]] = []
    for motion in (None, TRANSPORT):
        t0 = time.perf_counter()
        ag = agreement(motion)
        rows.append(row(f"anchor swing: {ag.case}, {AGREEMENT_S:g} s, testbed vs MuJoCo "
                        "RK4 2.4 kHz (max abs angle difference)", [time.perf_counter() - t0],
                        max_diff_rk4_2400hz_rad=ag.reference_rad,
                        max_diff_cell_rk2_1200hz_rad=ag.cell_rad,
                        max_angle_rad=ag.amplitude_rad))
    p = _cell_pendulums(BATCH)
    rng = np.random.default_rng(1)
    s0 = np.column_stack([rng.uniform(-0.2, 0.2, (BATCH, 2)), np.zeros((BATCH, 2))])
    one = tool_drive(TRANSPORT, TRANSPORT_S, CELL_RATE_HZ)
    drive = ToolDrive(one.rate_hz, *(np.repeat(getattr(one, f), BATCH, axis=0) for f in
                                     ("gravity", "linear_acceleration", "angular_velocity",
                                      "angular_acceleration")))
    steps = round(TRANSPORT_S * CELL_RATE_HZ) * CELL_SUBSTEPS
    dt = 1.0 / (CELL_RATE_HZ * CELL_SUBSTEPS)

    def testbed(kernel: str):
        return lambda: simulate_swing(p, drive, substeps=CELL_SUBSTEPS, initial=s0,
                                      store_every=CELL_SUBSTEPS, kernel=kernel)

    def mujoco_batch(integrator: str, motion: BaseMotion | None = TRANSPORT):
        models = [mujoco.MjModel.from_xml_string(
            swing_mjcf(p, i, motion=motion, dt_s=dt, integrator=integrator))
            for i in range(BATCH)]
        datas = [mujoco.MjData(mdl) for mdl in models]
        store = np.empty((BATCH, steps // CELL_SUBSTEPS + 1, 2))

        def go() -> None:
            for i, (mdl, d) in enumerate(zip(models, datas, strict=True)):
                mujoco.mj_resetData(mdl, d)
                if motion is not None:
                    d.qpos[:6] = motion.amplitudes
                d.qpos[-2:] = s0[i, :2]
                store[i, 0] = d.qpos[-2:]
                for s in range(steps // CELL_SUBSTEPS):     # one state per 240 Hz frame
                    mujoco.mj_step(mdl, d, nstep=CELL_SUBSTEPS)
                    store[i, s + 1] = d.qpos[-2:]
        return go, store

    t_kernel = time_call(testbed("numba"), repeats)
    t_numpy = time_call(testbed("numpy"), repeats)
    go_rk4, store_rk4 = mujoco_batch("RK4")
    t_rk4 = time_call(go_rk4, repeats)
    go_euler, _ = mujoco_batch("Euler")
    t_euler = time_call(go_euler, repeats)
    go_fixed, _ = mujoco_batch("RK4", None)
    t_fixed = time_call(go_fixed, repeats)
    # the timed runs integrate the same swings: compare the last ones
    diff = float(np.abs(testbed("numba")().angle - store_rk4).max())
    label = f"{BATCH} x {TRANSPORT_S:g}-s drives, 1.2 kHz, 1 thread"
    rows += [
        row(f"anchor swing: testbed kernel (numba, midpoint), {label}", t_kernel,
            experiments_per_s=BATCH / statistics.median(t_kernel)),
        row(f"anchor swing: testbed numpy reference (midpoint), {label}", t_numpy,
            experiments_per_s=BATCH / statistics.median(t_numpy)),
        row(f"anchor swing: MuJoCo {mujoco.__version__} RK4, mj_step loop, {label}", t_rk4,
            experiments_per_s=BATCH / statistics.median(t_rk4),
            ratio_to_kernel=_ratio(t_rk4, t_kernel), max_diff_to_kernel_rad=diff),
        row(f"anchor swing: MuJoCo {mujoco.__version__} Euler, mj_step loop, {label}", t_euler,
            experiments_per_s=BATCH / statistics.median(t_euler),
            ratio_to_kernel=_ratio(t_euler, t_kernel)),
        row(f"anchor swing: MuJoCo {mujoco.__version__} RK4, tool fixed (2 joints, cost floor), "
            f"{label}", t_fixed, experiments_per_s=BATCH / statistics.median(t_fixed),
            ratio_to_kernel=_ratio(t_fixed, t_kernel)),
    ]
    return rows


#: Waypoints of the predicted trajectory and edges per waypoint: 800 GPR queries.
WAYPOINTS = 200
EDGES = 4
#: The package of the prediction and planning anchors: a Table V package whose
#: time-optimal tau1 plan the embedded model accepts unrefined (first pickup, seed 2).
PACKAGE = "P12"


def _embedded():
    from fosplan.evaluation.table5 import package_pickups
    from fosplan.models.predictor import FOSPredictor, PackageState
    from fosplan.robot import Robot
    from fosplan.testbed import VirtualCell, table_one

    robot = Robot()
    predictor = FOSPredictor.default()
    pick = package_pickups(VirtualCell(robot), table_one()[PACKAGE], 1, 2, PACKAGE)[0]
    return robot, predictor, PackageState.from_observation(pick.observation)


def fos_rows(repeats: int) -> list[dict[str, object]]:
    """The embedded FOS chain and its GPR against a bare scikit-learn GPR predict.

    The bare GPR has Model 3's kernel (``C · RQ + White`` with the embedded
    hyperparameters, held fixed) and as many training points as the embedded model,
    drawn at random in its 4 standardized features; it predicts 800 random points.
    """
    from sklearn.gaussian_process import GaussianProcessRegressor
    from timing import row, time_call  # benchmarks/timing.py

    from fosplan.planning import min_jerk_move

    robot, predictor, state = _embedded()
    q0 = np.deg2rad([0, 30, 0, -90, 0, 60, 0])
    traj = min_jerk_move(q0, q0 + np.deg2rad([40, 20, 0, 20, 0, 30, 45]), robot.limits)
    t = np.linspace(0.0, traj.duration, WAYPOINTS)
    q, qd, qdd = traj.sample(t)
    chain = predictor.for_planning(state)
    gp = predictor.fos
    rng = np.random.default_rng(2)
    x_train = rng.standard_normal((gp.n_train_, 4))
    y_train = 1.0 + 0.3 * rng.standard_normal(gp.n_train_)
    bare = GaussianProcessRegressor(kernel=gp.kernel_, optimizer=None,
                                    normalize_y=False).fit(x_train, y_train)
    z = rng.standard_normal((WAYPOINTS * EDGES, 4))
    x = z * gp.x_scale_ + gp.x_mean_           # the same points in the embedded model's units
    t_chain = time_call(lambda: chain(t, q, qd, qdd), repeats)
    t_gp = time_call(lambda: gp.predict(x), repeats)
    t_gp_std = time_call(lambda: gp.predict(x, return_std=True), repeats)
    t_bare = time_call(lambda: bare.predict(z), repeats)
    t_bare_std = time_call(lambda: bare.predict(z, return_std=True), repeats)
    n = f"{WAYPOINTS * EDGES} points, {gp.n_train_} training points"
    return [
        row(f"anchor FOS: embedded predictor ({predictor.fos_model} model), {WAYPOINTS} "
            f"samples x {EDGES} edges (TCP motion + Models 1-3)", t_chain,
            ratio_to_sklearn=_ratio(t_chain, t_bare)),
        row(f"anchor FOS: embedded Model 3 GPR mean, {n}", t_gp,
            ratio_to_sklearn=_ratio(t_gp, t_bare)),
        row(f"anchor FOS: embedded Model 3 GPR mean + std, {n}", t_gp_std,
            ratio_to_sklearn=_ratio(t_gp_std, t_bare_std)),
        row(f"anchor FOS: scikit-learn GaussianProcessRegressor.predict (mean), {n}", t_bare),
        row(f"anchor FOS: scikit-learn GaussianProcessRegressor.predict (mean + std), {n}",
            t_bare_std),
    ]


def planning_rows(repeats: int) -> list[dict[str, object]]:
    """plan() on tau1 against one bare TOPP-RA solve with the same limits, grid and path."""
    from timing import row, time_call  # benchmarks/timing.py
    from toppra.algorithm import TOPPRA

    from fosplan.planning import joint_path, plan
    from fosplan.planning.timing import DEFAULT_GRID_POINTS
    from fosplan.planning.topp import joint_limit_constraints

    robot, predictor, state = _embedded()
    path = joint_path(robot, "tau1").path
    fos = predictor.for_planning(state)
    s0, s1 = (float(v) for v in path.path_interval)
    grid = np.linspace(s0, s1, DEFAULT_GRID_POINTS)

    def bare():
        # the solver setup of fosplan.planning.topp.solve_rest_to_rest, rest to rest
        return TOPPRA(joint_limit_constraints(robot.limits), path, gridpoints=grid,
                      solver_wrapper="seidel",
                      parametrizer="ParametrizeConstAccel").compute_trajectory(0.0, 0.0)

    t_bare = time_call(bare, repeats)
    rows = []
    # plan() keeps the time-optimal timing of a path object while it lives (a cell plans
    # the same paths for every package): "path seen" reuses it, "new path object" times
    # a shallow copy of the path each call, so that TOPP-RA runs every time.
    for strategy in ("fast", "optimized"):
        res = plan(robot, path, fos, strategy=strategy)
        for label, make in (("path seen", lambda: path), ("new path object",
                                                          lambda: copy.copy(path))):
            times = time_call(lambda s=strategy, m=make: plan(robot, m(), fos, strategy=s),
                              repeats)
            rows.append(row(f"anchor planning: plan(tau1, {PACKAGE}, strategy={strategy!r}, "
                            f"embedded model), {label}", times,
                            ratio_to_toppra=_ratio(times, t_bare), duration_s=res.duration_s,
                            refined_with=res.refined_with or "-", status=res.status.value))
    rows.append(row(f"anchor planning: bare toppra TOPPRA.compute_trajectory, tau1, "
                    f"{DEFAULT_GRID_POINTS} grid points, joint v/a limits", t_bare,
                    duration_s=float(bare().duration)))
    # The TOPP-RA solve itself: the compiled reachability kernel against toppra's
    # Seidel LP on the same constraint objects, path and grid (joint limits alone).
    from fosplan.planning.topp import solve_rest_to_rest

    cons = joint_limit_constraints(robot.limits)
    ref, _ = solve_rest_to_rest(cons, path, grid, solver_wrapper="seidel")
    got, _ = solve_rest_to_rest(cons, path, grid, solver_wrapper="compiled")
    t_seidel = time_call(lambda: solve_rest_to_rest(cons, path, grid,
                                                    solver_wrapper="seidel"), repeats)
    t_kernel = time_call(lambda: solve_rest_to_rest(cons, path, grid,
                                                    solver_wrapper="compiled"), repeats)
    rows.append(row(f"anchor TOPP-RA: compiled reachability kernel, tau1, "
                    f"{DEFAULT_GRID_POINTS} grid points", t_kernel,
                    ratio_to_toppra_seidel=_ratio(t_kernel, t_seidel),
                    max_rel_diff_sd=float(np.max(np.abs(got - ref)
                                                 / np.maximum(np.abs(ref), 1e-12)))))
    rows.append(row(f"anchor TOPP-RA: toppra TOPPRA.compute_parameterization (seidel), tau1, "
                    f"{DEFAULT_GRID_POINTS} grid points", t_seidel))
    return rows


def run(repeats: int = 5) -> list[dict[str, object]]:
    """Every anchor row (see the module docstring), in one process."""
    return swing_rows(repeats) + fos_rows(repeats) + planning_rows(repeats)


if __name__ == "__main__":
    for r in run(3):
        print(r)
