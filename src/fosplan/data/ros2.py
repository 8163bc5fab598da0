"""ROS 2 trajectories without ROS: ``trajectory_msgs/msg/JointTrajectory`` bags and goals.

A planned :class:`~fosplan.core.Trajectory` is written as one JointTrajectory message
into a rosbag2 bag (MCAP or SQLite3 storage) with positions, velocities, accelerations
and ``time_from_start`` for every sample, so that a ``joint_trajectory_controller``
interpolating the points with quintic splines reproduces the motion that fosplan
evaluated; or as the YAML goal of ``ros2 action send_goal ... FollowJointTrajectory``.
Bags are written and read with ``rosbags`` (pure Python; no ROS installation).

A rosbag2 bag is a folder (``metadata.yaml`` and the storage file). It is written
into a temporary folder beside the target and renamed into place when complete, so
an interrupted export never leaves half a bag.
"""

from __future__ import annotations

import logging
import shutil
from pathlib import Path
from typing import Any, Final

import numpy as np

from fosplan.core import Trajectory
from fosplan.core.io import make_temp_dir, replace_dir
from fosplan.errors import FileFormatError, ValidationError

__all__ = [
    "BAG_STORAGES",
    "JOINT_NAME_SETS",
    "TRAJECTORY_TOPIC",
    "goal_yaml",
    "joint_names_of",
    "joint_trajectory_points",
    "read_trajectory_bag",
    "write_trajectory_bag",
]

logger = logging.getLogger(__name__)

#: Joint names of the KUKA LBR iiwa 7 in common ROS 2 stacks: ``iiwa`` (iiwa_ros2,
#: ``iiwa_joint_1..7``) and ``lbr`` (lbr_fri_ros2_stack, ``lbr_A1..A7``).
JOINT_NAME_SETS: Final = {
    "iiwa": tuple(f"iiwa_joint_{i}" for i in range(1, 8)),
    "lbr": tuple(f"lbr_A{i}" for i in range(1, 8)),
}
#: Storage of a bag, by the suffix of its folder name.
BAG_STORAGES: Final = {".mcap": "mcap", ".db3": "sqlite3"}
#: Topic of the exported trajectory.
TRAJECTORY_TOPIC: Final = "/fosplan/joint_trajectory"
_MSGTYPE: Final = "trajectory_msgs/msg/JointTrajectory"
#: Longest trajectory exported, points (one message; the trajectory files' own cap).
MAX_POINTS: Final = 100_000


def joint_names_of(names: str | tuple[str, ...] | list[str], n_joints: int) -> tuple[str, ...]:
    """Joint names from a set name of :data:`JOINT_NAME_SETS` or an explicit list.

    Raises
    ------
    ValidationError
        For an unknown set, a count other than ``n_joints`` or repeated names.
    """
    if isinstance(names, str):
        if names not in JOINT_NAME_SETS:
            # a comma-separated list is accepted as well
            out = tuple(s.strip() for s in names.split(",")) if "," in names else None
            if out is None:
                raise ValidationError(f"joint names {names!r}: give one of "
                                      f"{', '.join(JOINT_NAME_SETS)} or {n_joints} names "
                                      "separated by commas", field="joint_names")
        else:
            out = JOINT_NAME_SETS[names]
    else:
        out = tuple(str(s) for s in names)
    if len(out) != n_joints or len(set(out)) != len(out) or not all(out):
        raise ValidationError(f"{len(out)} joint names {list(out)} for {n_joints} joints: "
                              f"need {n_joints} distinct non-empty names", field="joint_names")
    return out


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _split_seconds(seconds: float) -> tuple[int, int]:
    """``builtin_interfaces/Duration`` of ``seconds``: whole seconds and nanoseconds."""
    sec = int(np.floor(seconds))
    nsec = round((seconds - sec) * 1e9)
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return sec, nsec


def _duration(ts, seconds: float):
    sec, nsec = _split_seconds(seconds)
    return ts.types["builtin_interfaces/msg/Duration"](sec=sec, nanosec=nsec)


def joint_trajectory_points(trajectory: Trajectory) -> list[dict[str, Any]]:
    """The ``trajectory_msgs/JointTrajectoryPoint`` of every sample, as plain data.

    What the bag, the action goal and the planning service carry: one point per sample
    with the exact float64 values of the trajectory.

    Parameters
    ----------
    trajectory : Trajectory
        The plan (T samples, n joints).

    Returns
    -------
    list of dict, length T
        ``positions`` (rad), ``velocities`` (rad/s), ``accelerations`` (rad/s^2), each a
        list of n floats, and ``time_from_start`` ``{"sec": int, "nanosec": int}``
        counted from the first sample (rounded to the nearest nanosecond).
    """
    t0 = float(trajectory.t[0])
    q, qd, qdd = (np.asarray(a, dtype=np.float64).tolist()
                  for a in (trajectory.q, trajectory.qd, trajectory.qdd))
    points: list[dict[str, Any]] = []
    for i, ti in enumerate(np.asarray(trajectory.t, dtype=np.float64).tolist()):
        sec, nsec = _split_seconds(ti - t0)
        points.append({"positions": q[i], "velocities": qd[i], "accelerations": qdd[i],
                       "time_from_start": {"sec": sec, "nanosec": nsec}})
    return points


def _message(trajectory: Trajectory, joint_names: tuple[str, ...], ts):
    types = ts.types
    header = types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="")
    point = types["trajectory_msgs/msg/JointTrajectoryPoint"]
    t0 = float(trajectory.t[0])
    points = [point(positions=np.asarray(trajectory.q[i], dtype=np.float64),
                    velocities=np.asarray(trajectory.qd[i], dtype=np.float64),
                    accelerations=np.asarray(trajectory.qdd[i], dtype=np.float64),
                    effort=np.empty(0, dtype=np.float64),
                    time_from_start=_duration(ts, float(trajectory.t[i]) - t0))
              for i in range(trajectory.t.shape[0])]
    return types[_MSGTYPE](header=header, joint_names=list(joint_names), points=points)


def write_trajectory_bag(trajectory: Trajectory, path: str | Path, *,
                         joint_names: str | tuple[str, ...] = "iiwa",
                         topic: str = TRAJECTORY_TOPIC, overwrite: bool = False) -> Path:
    """Write ``trajectory`` as one JointTrajectory message into a rosbag2 bag.

    Parameters
    ----------
    trajectory : Trajectory
        The plan (T samples, n joints); ``time_from_start`` counts from its first sample.
    path : str or Path
        The bag folder; its suffix picks the storage (:data:`BAG_STORAGES`: ``.mcap``
        or ``.db3``). Replay with ``ros2 bag play PATH``.
    joint_names : str or tuple of str
        A set of :data:`JOINT_NAME_SETS`, or the n names.
    topic : str
        Topic of the message.
    overwrite : bool
        Replace an existing bag at ``path``.

    Returns
    -------
    Path
        The bag folder.
    """
    out = Path(path)
    storage = BAG_STORAGES.get(out.suffix.lower())
    if storage is None:
        raise ValidationError(f"bag {out}: the folder name must end in .mcap or .db3 "
                              "(the storage)", field="path")
    if not isinstance(trajectory, Trajectory):
        raise ValidationError(f"trajectory must be a Trajectory, got {type(trajectory).__name__}")
    if trajectory.t.shape[0] > MAX_POINTS:
        raise ValidationError(f"{trajectory.t.shape[0]} points > {MAX_POINTS} points per "
                              "JointTrajectory message", field="trajectory")
    if not topic.startswith("/"):
        raise ValidationError(f"topic {topic!r} must start with '/'", field="topic")
    if out.exists() and not overwrite:
        raise ValidationError(f"{out} exists; pass overwrite=True to replace it", field="path")
    if not out.parent.is_dir():
        raise ValidationError(f"the folder of {out} does not exist", field="path")
    names = joint_names_of(joint_names, trajectory.q.shape[1])
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = _typestore()
    msg = _message(trajectory, names, ts)
    tmp = make_temp_dir(out)
    try:
        bag = tmp / out.name
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        with Writer(bag, version=9, storage_plugin=plugin) as writer:
            conn = writer.add_connection(topic, _MSGTYPE, typestore=ts)
            writer.write(conn, 0, ts.serialize_cdr(msg, _MSGTYPE))
        replace_dir(bag, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    logger.info("wrote %d points of %d joints to %s (%s, topic %s)", trajectory.t.shape[0],
                len(names), out, storage, topic)
    return out


def read_trajectory_bag(path: str | Path, *, topic: str | None = None
                        ) -> tuple[Trajectory, tuple[str, ...]]:
    """Read the first JointTrajectory message of a rosbag2 bag back into a Trajectory.

    Parameters
    ----------
    path : str or Path
        The bag folder.
    topic : str, optional
        Topic to read; the first JointTrajectory topic by default.

    Returns
    -------
    trajectory : Trajectory
        Samples at ``time_from_start`` (s), positions, velocities, accelerations.
    joint_names : tuple of str
    """
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    p = Path(path)
    if not p.is_dir():
        raise FileFormatError(p, "a rosbag2 bag is a folder with metadata.yaml; not found")
    ts = _typestore()
    try:
        with Reader(p) as reader:
            conns = [c for c in reader.connections if c.msgtype == _MSGTYPE
                     and (topic is None or c.topic == topic)]
            if not conns:
                raise FileFormatError(p, f"no {_MSGTYPE} messages"
                                      + (f" on {topic}" if topic else ""))
            for _conn, _stamp, raw in reader.messages(connections=conns[:1]):
                msg = ts.deserialize_cdr(raw, _MSGTYPE)
                break
    except ReaderError as exc:
        raise FileFormatError(p, f"not a readable rosbag2 bag ({exc})") from None
    if not msg.points:
        raise FileFormatError(p, "the JointTrajectory message has no points")
    n = len(msg.joint_names)
    t = np.array([pt.time_from_start.sec + 1e-9 * pt.time_from_start.nanosec
                  for pt in msg.points])

    def stack(field: str) -> np.ndarray:
        rows = [np.asarray(getattr(pt, field), dtype=np.float64) for pt in msg.points]
        if any(r.shape != (n,) for r in rows):
            raise FileFormatError(p, f"every point needs {n} {field} (one per joint name)")
        return np.vstack(rows)

    return Trajectory(t, stack("positions"), stack("velocities"),
                      stack("accelerations")), tuple(msg.joint_names)


def goal_yaml(trajectory: Trajectory, joint_names: str | tuple[str, ...] = "iiwa") -> str:
    """The FollowJointTrajectory goal of ``trajectory`` as YAML (``ros2 action send_goal``).

    Usage on a cell: ``ros2 action send_goal /CONTROLLER/follow_joint_trajectory
    control_msgs/action/FollowJointTrajectory "$(cat goal.yaml)"``. Numbers carry 17
    significant digits, so the goal holds exactly the evaluated samples.
    """
    names = joint_names_of(joint_names, trajectory.q.shape[1])

    def vec(v: list[float]) -> str:
        return "[" + ", ".join(repr(float(x)) for x in v) + "]"

    lines = ["trajectory:", "  joint_names: [" + ", ".join(names) + "]", "  points:"]
    for p in joint_trajectory_points(trajectory):
        stamp = p["time_from_start"]
        lines += [f"  - positions: {vec(p['positions'])}",
                  f"    velocities: {vec(p['velocities'])}",
                  f"    accelerations: {vec(p['accelerations'])}",
                  f"    time_from_start: {{sec: {stamp['sec']}, nanosec: {stamp['nanosec']}}}"]
    return "\n".join(lines) + "\n"
