"""MoCap runs from ROS bags: a recorded transport becomes ``NAME.npz`` + ``NAME.json``.

Read with ``rosbags`` (pure Python, no ROS installation): a rosbag2 folder (MCAP or
SQLite3 storage) or a ROS 1 ``.bag`` file. The topics (:class:`BagTopics`):

- the **tool pose**, ``geometry_msgs/msg/PoseStamped`` (or ``TransformStamped``), or
  ``tf2_msgs/msg/TFMessage`` with the parent and child frame names of the tool's
  transform; its timestamps define the frames of the run;
- the **envelope markers**, ``visualization_msgs/msg/MarkerArray`` (``SPHERE`` markers,
  one point each, or ``POINTS`` / ``SPHERE_LIST`` markers with many), a single
  ``Marker`` or ``sensor_msgs/msg/PointCloud2`` (fields ``x``, ``y``, ``z``); each tool
  frame takes the marker message nearest in time within half a frame, else none;
- optionally the **inner object**'s pose (interpolated onto the tool frames), a
  ``sensor_msgs/msg/JointState`` (positions interpolated, stored as the extra array
  ``joint_position`` with ``joint_names`` in the metadata) and a ``PointCloud2`` at
  pickup (its first message is saved beside the run as ``NAME.pickup.ply``, named in
  the metadata as ``pickup_cloud``).

Times come from the message headers (the bag's receive times where a header stamp is
zero). Every position is taken in the tool pose's parent frame; a marker message in
another frame is an error. Velocities and accelerations are derived as for C3D
(:func:`fosplan.data.mocap.build.derive_tool_motion`). :func:`write_mocap_bag` writes a run as
such a bag (for round trips and tests).
"""

from __future__ import annotations

import logging
import os
import shutil
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from fosplan.core.io import make_temp_dir, replace_dir
from fosplan.data.mocap import MocapRun
from fosplan.data.mocap.build import LOWPASS_CUTOFF_HZ, RunInfo, assemble_run
from fosplan.errors import FileFormatError, ValidationError

__all__ = [
    "BAG_SUFFIXES",
    "DEFAULT_TOPICS",
    "BagTopics",
    "ImportedBag",
    "decode_point_cloud2",
    "import_rosbag",
    "make_header",
    "make_message",
    "point_cloud2_message",
    "write_mocap_bag",
]

logger = logging.getLogger(__name__)

#: Bag kinds by suffix: rosbag2 folders (``.mcap``, ``.db3``, or any folder with a
#: ``metadata.yaml``) and ROS 1 files (``.bag``).
BAG_SUFFIXES: Final = {".mcap": "rosbag2 (mcap)", ".db3": "rosbag2 (sqlite3)",
                       ".bag": "ROS 1"}
POSE_STAMPED: Final = "geometry_msgs/msg/PoseStamped"
TRANSFORM_STAMPED: Final = "geometry_msgs/msg/TransformStamped"
TF_MESSAGE: Final = "tf2_msgs/msg/TFMessage"
MARKER_ARRAY: Final = "visualization_msgs/msg/MarkerArray"
MARKER: Final = "visualization_msgs/msg/Marker"
POINT_CLOUD2: Final = "sensor_msgs/msg/PointCloud2"
JOINT_STATE: Final = "sensor_msgs/msg/JointState"
_POSE_TYPES: Final = (POSE_STAMPED, TRANSFORM_STAMPED, TF_MESSAGE)
_MARKER_TYPES: Final = (MARKER_ARRAY, MARKER, POINT_CLOUD2)
# PointField datatypes (sensor_msgs/msg/PointField) -> numpy type
_PF_TYPES: Final = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
# Marker types read as one point at the pose, and as a list of points
_ONE_POINT: Final = (1, 2, 3)  # CUBE, SPHERE, CYLINDER
_POINT_LIST: Final = (6, 7, 8)  # CUBE_LIST, SPHERE_LIST, POINTS


@dataclass(frozen=True)
class BagTopics:
    """Which topics of a bag make the run.

    Parameters
    ----------
    pose : str, default "/tool/pose"
        Tool pose topic: PoseStamped or TransformStamped, or TFMessage (then
        ``tf_parent`` and ``tf_child`` are required; ``/tf`` is the usual topic).
    markers : str, default "/envelope/markers"
        Envelope markers: MarkerArray, Marker or PointCloud2.
    tf_parent, tf_child : str, optional
        Frame names of the tool's transform in a TFMessage (leading ``/`` ignored).
    object : str, optional
        Inner object pose topic (PoseStamped, TransformStamped, or TFMessage with
        ``object_child`` as child of ``tf_parent``).
    object_child : str, optional
        Child frame of the object's transform in a TFMessage.
    joint_states : str, optional
        JointState topic.
    pickup_cloud : str, optional
        PointCloud2 topic of the package at pickup.
    """

    pose: str = "/tool/pose"
    markers: str = "/envelope/markers"
    tf_parent: str | None = None
    tf_child: str | None = None
    object: str | None = None
    object_child: str | None = None
    joint_states: str | None = None
    pickup_cloud: str | None = None


#: The default topics.
DEFAULT_TOPICS: Final = BagTopics()


@dataclass(frozen=True)
class ImportedBag:
    """A run read from a bag, with what goes beside it.

    Attributes
    ----------
    run : MocapRun
    extra_arrays : dict of str to ndarray
        ``joint_position`` (N, J), rad or m, when a JointState topic was read.
    point_clouds : dict of str to ndarray
        ``NAME.pickup.ply`` -> (K, 3) points, m, when a pickup cloud was read.
    """

    run: MocapRun
    extra_arrays: dict[str, np.ndarray]
    point_clouds: dict[str, np.ndarray]


def _frame(name: str) -> str:
    return name.lstrip("/")


def _stamp(header: Any, log_ns: int) -> float:
    s = header.stamp
    ns = int(s.sec) * 1_000_000_000 + int(getattr(s, "nanosec", getattr(s, "nsec", 0)))
    return (ns if ns else log_ns) * 1e-9


def _typestore(ros1: bool):
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)


def _open_reader(path: Path):
    from rosbags.highlevel import AnyReader

    if not path.exists():
        raise FileFormatError(path, "no such bag (a rosbag2 folder or a ROS 1 .bag file)")
    ros1 = path.is_file()
    if not ros1 and not (path / "metadata.yaml").is_file():
        raise FileFormatError(path, "is a folder without metadata.yaml: not a rosbag2 bag")
    return AnyReader([path], default_typestore=_typestore(ros1))


def _topics_listing(reader) -> str:
    return ", ".join(f"{c.topic} ({c.msgtype})" for c in
                     sorted(reader.connections, key=lambda c: c.topic)) or "(none)"


def _connections(reader, path: Path, topic: str, types: tuple[str, ...], role: str) -> list:
    conns = [c for c in reader.connections if c.topic == topic]
    if not conns:
        raise FileFormatError(path, f"no topic {topic!r} for the {role}; the bag holds "
                              f"{_topics_listing(reader)}")
    bad = sorted({c.msgtype for c in conns if c.msgtype not in types})
    if bad:
        raise FileFormatError(path, f"topic {topic} ({role}) has type {', '.join(bad)}; "
                              f"expected {' or '.join(types)}")
    return conns


def _messages(reader, conns) -> Iterable[tuple[int, str, Any]]:
    for conn, log_ns, raw in reader.messages(connections=conns):
        yield log_ns, conn.msgtype, reader.deserialize(raw, conn.msgtype)


def _read_poses(reader, path: Path, topic: str, *, parent: str | None, child: str | None,
                role: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """Times (s), positions (m), quaternions (xyzw) and the parent frame of a pose topic."""
    conns = _connections(reader, path, topic, _POSE_TYPES, role)
    if any(c.msgtype == TF_MESSAGE for c in conns) and not (parent and child):
        raise ValidationError(f"topic {topic} is a TFMessage: name the {role}'s parent and "
                              "child frames (--tf-parent, --tf-child)", field="tf_parent")
    ts, pos, quat, frames = [], [], [], set()
    for log_ns, msgtype, msg in _messages(reader, conns):
        if msgtype == TF_MESSAGE:
            items = [tr for tr in msg.transforms if _frame(tr.header.frame_id) == _frame(parent)
                     and _frame(tr.child_frame_id) == _frame(child)]
        else:
            items = [msg]
        for m in items:
            if msgtype == POSE_STAMPED:
                p, q = m.pose.position, m.pose.orientation
            else:
                p, q = m.transform.translation, m.transform.rotation
            ts.append(_stamp(m.header, log_ns))
            pos.append((p.x, p.y, p.z))
            quat.append((q.x, q.y, q.z, q.w))
            frames.add(_frame(m.header.frame_id))
    if not ts:
        what = f" with parent {parent!r} and child {child!r}" if parent else ""
        raise FileFormatError(path, f"topic {topic} holds no {role}{what}")
    t = np.asarray(ts)
    order = np.argsort(t, kind="stable")
    t = t[order]
    keep = np.r_[True, np.diff(t) > 0]
    if not keep.all():
        logger.warning("%s: %d messages on %s repeat a timestamp; the first is kept", path,
                       int((~keep).sum()), topic)
    sel = order[keep]
    frame = frames.pop() if len(frames) == 1 else ""
    if frames:
        raise FileFormatError(path, f"topic {topic} mixes the frames {sorted({frame, *frames})}")
    return t[keep], np.asarray(pos)[sel], np.asarray(quat)[sel], frame


def decode_point_cloud2(msg: Any) -> np.ndarray:
    """The ``x, y, z`` of a ``sensor_msgs/msg/PointCloud2`` as (K, 3) float64, NaN rows dropped.

    Raises
    ------
    ValidationError
        If a field ``x``, ``y`` or ``z`` is missing, has a count other than 1, an unknown
        datatype, or the data is shorter than ``width * height * point_step``.
    """
    fields = {f.name: f for f in msg.fields}
    n = int(msg.width) * int(msg.height)
    endian = ">" if msg.is_bigendian else "<"
    cols = []
    data = np.asarray(msg.data, dtype=np.uint8).tobytes()
    if len(data) < n * int(msg.point_step):
        raise ValidationError(f"PointCloud2 holds {len(data)} bytes, fewer than {n} points x "
                              f"{msg.point_step} bytes")
    for name in ("x", "y", "z"):
        f = fields.get(name)
        if f is None or int(f.datatype) not in _PF_TYPES or int(f.count) != 1:
            raise ValidationError(f"PointCloud2 field {name!r} is missing or not a scalar "
                                  f"(fields: {', '.join(fields) or 'none'})")
        dt = np.dtype(endian + _PF_TYPES[int(f.datatype)])
        cols.append(np.ndarray((n,), dtype=dt, buffer=data, offset=int(f.offset),
                               strides=(int(msg.point_step),)).astype(np.float64))
    pts = np.stack(cols, axis=1) if n else np.zeros((0, 3))
    return pts[np.all(np.isfinite(pts), axis=1)]


def _marker_points(msg: Any, msgtype: str) -> tuple[np.ndarray, set[str]]:
    """Points (K, 3) of one marker message and the frames they are given in."""
    from scipy.spatial.transform import Rotation

    if msgtype == POINT_CLOUD2:
        return decode_point_cloud2(msg), {_frame(msg.header.frame_id)}
    markers = msg.markers if msgtype == MARKER_ARRAY else [msg]
    out, frames = [], set()
    for m in markers:
        if int(m.action) != 0:  # DELETE, DELETEALL
            continue
        frames.add(_frame(m.header.frame_id))
        p, q = m.pose.position, m.pose.orientation
        origin = np.array([p.x, p.y, p.z])
        if int(m.type) in _ONE_POINT:
            out.append(origin[None])
        elif int(m.type) in _POINT_LIST and m.points:
            local = np.array([(v.x, v.y, v.z) for v in m.points], dtype=np.float64)
            quat = np.array([q.x, q.y, q.z, q.w])
            rot = Rotation.from_quat(quat) if np.linalg.norm(quat) > 0 else Rotation.identity()
            out.append(rot.apply(local) + origin)
    pts = np.concatenate(out) if out else np.zeros((0, 3))
    return pts[np.all(np.isfinite(pts), axis=1)], frames


def _read_markers(reader, path: Path, topic: str, frame: str
                  ) -> tuple[np.ndarray, list[np.ndarray]]:
    conns = _connections(reader, path, topic, _MARKER_TYPES, "envelope markers")
    ts, clouds = [], []
    for log_ns, msgtype, msg in _messages(reader, conns):
        pts, frames = _marker_points(msg, msgtype)
        other = {f for f in frames if f and frame and f != frame}
        if other:
            raise FileFormatError(path, f"markers on {topic} are in frame {sorted(other)[0]!r}, "
                                  f"the tool pose in {frame!r}: publish them in one frame")
        header = msg.markers[0].header if msgtype == MARKER_ARRAY and msg.markers else getattr(
            msg, "header", None)
        ts.append(_stamp(header, log_ns) if header is not None else log_ns * 1e-9)
        clouds.append(pts)
    order = np.argsort(np.asarray(ts), kind="stable")
    return np.asarray(ts)[order], [clouds[i] for i in order]


def _nearest(t: np.ndarray, ts: np.ndarray, tol: float) -> np.ndarray:
    """Index into ``ts`` of the sample nearest each ``t`` within ``tol`` s, else -1."""
    if not ts.size:
        return np.full(t.shape, -1)
    j = np.clip(np.searchsorted(ts, t), 1, max(ts.size - 1, 1))
    lo = np.maximum(j - 1, 0)
    best = np.where(np.abs(ts[lo] - t) <= np.abs(ts[np.minimum(j, ts.size - 1)] - t), lo,
                    np.minimum(j, ts.size - 1))
    return np.where(np.abs(ts[best] - t) <= tol, best, -1)


def _read_joint_states(reader, path: Path, topic: str, t: np.ndarray
                       ) -> tuple[np.ndarray, list[str]]:
    conns = _connections(reader, path, topic, (JOINT_STATE,), "joint states")
    ts, rows, names = [], [], None
    for log_ns, _, msg in _messages(reader, conns):
        if names is None:
            names = list(msg.name)
        if list(msg.name) != names:
            raise FileFormatError(path, f"joint names on {topic} change from {names} to "
                                  f"{list(msg.name)}")
        ts.append(_stamp(msg.header, log_ns))
        rows.append(np.asarray(msg.position, dtype=np.float64))
    if not ts or any(r.shape != (len(names),) for r in rows):
        raise FileFormatError(path, f"topic {topic} holds no joint positions (one per name)")
    order = np.argsort(ts)
    tj, q = np.asarray(ts)[order], np.stack(rows)[order]
    return np.stack([np.interp(t, tj, q[:, j]) for j in range(q.shape[1])], axis=1), names


def _first_cloud(reader, path: Path, topic: str) -> np.ndarray:
    conns = _connections(reader, path, topic, (POINT_CLOUD2,), "pickup cloud")
    for _, _, msg in _messages(reader, conns):
        pts = decode_point_cloud2(msg)
        if pts.shape[0]:
            return pts
    raise FileFormatError(path, f"topic {topic} holds no point (pickup cloud)")


def import_rosbag(path: str | os.PathLike[str], info: RunInfo, topics: BagTopics = DEFAULT_TOPICS,
                  *, cup_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
                  cutoff_hz: float | None = LOWPASS_CUTOFF_HZ) -> ImportedBag:
    """Read a recorded transport from a bag as a MoCap run.

    Parameters
    ----------
    path : str or os.PathLike
        A rosbag2 folder (``metadata.yaml`` with MCAP or SQLite3 storage) or a ROS 1
        ``.bag`` file.
    info : RunInfo
        Name, masses, dimensions and levels of the run.
    topics : BagTopics
        Topic names (:data:`DEFAULT_TOPICS`).
    cup_offset_m : tuple of 3 float, default (0, 0, 0)
        Suction cup position in the tool frame, m.
    cutoff_hz : float or None
        Low-pass of the derived velocities, Hz (None: unfiltered).

    Returns
    -------
    ImportedBag
        The run (frames = tool pose messages, times from 0) and its side data.

    Raises
    ------
    FileFormatError
        If the bag cannot be read, a topic is missing (the message lists the topics
        present with their types) or has another type, or holds no usable message.
    ValidationError
        If the result is not a valid run.
    """
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error

    p = Path(path)
    errors = (AnyReaderError, Reader1Error, Reader2Error)
    try:
        with _open_reader(p) as reader:
            t_abs, pos, quat, frame = _read_poses(reader, p, topics.pose,
                                                  parent=topics.tf_parent,
                                                  child=topics.tf_child, role="tool pose")
            if t_abs.size < 2:
                raise FileFormatError(p, f"topic {topics.pose} holds {t_abs.size} tool pose(s); "
                                      "a run needs at least 2")
            period = float(np.median(np.diff(t_abs)))
            tm, clouds = _read_markers(reader, p, topics.markers, frame)
            idx = _nearest(t_abs, tm, 0.5 * period)
            markers = [clouds[i] if i >= 0 else np.zeros((0, 3)) for i in idx]
            obj = None
            if topics.object:
                to, po, _, _ = _read_poses(reader, p, topics.object, parent=topics.tf_parent,
                                           child=topics.object_child, role="object pose")
                obj = np.stack([np.interp(t_abs, to, po[:, j]) for j in range(3)], axis=1)
            extra_arrays: dict[str, np.ndarray] = {}
            names: list[str] | None = None
            if topics.joint_states:
                extra_arrays["joint_position"], names = _read_joint_states(
                    reader, p, topics.joint_states, t_abs)
            clouds_out: dict[str, np.ndarray] = {}
            if topics.pickup_cloud:
                clouds_out[f"{info.name}.pickup.ply"] = _first_cloud(reader, p,
                                                                     topics.pickup_cloud)
    except errors as exc:
        raise FileFormatError(p, f"not a readable bag ({' '.join(str(exc).split())})") from None
    from scipy.spatial.transform import Rotation

    cup0 = pos[0] + Rotation.from_quat(quat[0]).apply(np.asarray(cup_offset_m, dtype=float))
    matched = int((idx >= 0).sum())
    prov: dict[str, Any] = {
        "format": "rosbag", "file": p.name, "frame_id": frame, "t0_s": float(t_abs[0]),
        "topics": {k: v for k, v in vars(topics).items() if v},
        "marker_messages": len(clouds), "frames_with_markers": matched,
        "cup_offset_tool_m": [float(x) for x in cup_offset_m],
    }
    if matched < t_abs.size:
        logger.warning("%s: %d of %d tool frames have no marker message within half a frame",
                       p, t_abs.size - matched, t_abs.size)
    if names is not None:
        prov["joint_names"] = names
    if clouds_out:
        prov["pickup_cloud"] = next(iter(clouds_out))
    run = assemble_run(info, t_abs - t_abs[0], pos, quat, markers, cup_pos0=cup0,
                       object_pos=obj, cutoff_hz=cutoff_hz, source=f"ROS bag {p.name}",
                       provenance=prov)
    if clouds_out:
        # name the side file at the top level too, where a reader looks for it
        meta = dict(run.metadata)
        meta["pickup_cloud"] = next(iter(clouds_out))
        run = MocapRun(name=run.name, **{k: getattr(run, k) for k in _ARRAYS}, metadata=meta)
    logger.info("imported %s: %d frames, %d with markers", p, run.n_frames, matched)
    return ImportedBag(run, extra_arrays, clouds_out)


_ARRAYS: Final = ("t", "tool_pos", "tool_quat_xyzw", "tool_vel", "tool_acc", "object_pos",
                  "object_vel", "object_acc", "marker_xyz", "marker_offsets",
                  "suction_cup_pos0")


# ----------------------------------------------------------------- writing bags


def make_message(ts, msgtype: str, **given: Any) -> Any:
    """A message of ``msgtype`` with ``given`` fields and defaults for the rest."""
    cls = ts.types[msgtype]
    kwargs = {}
    for name, f in cls.__dataclass_fields__.items():
        if name in given:
            kwargs[name] = given[name]
            continue
        ann = str(f.type)
        if ann.startswith("ClassVar"):
            continue
        if ann == "int":
            kwargs[name] = 0
        elif ann == "float":
            kwargs[name] = 0.0
        elif ann == "str":
            kwargs[name] = ""
        elif ann == "bool":
            kwargs[name] = False
        elif ann.startswith("list"):
            kwargs[name] = []
        elif ann.startswith("np.ndarray"):
            dt = ann.rsplit("np.", 1)[-1].rstrip("]")
            kwargs[name] = np.zeros(0, dtype=np.dtype(dt))
        else:
            kwargs[name] = make_message(ts, ann.replace("__", "/"))
    return cls(**kwargs)


def make_header(ts, t_s: float, frame: str) -> Any:
    """A ``std_msgs/msg/Header`` stamped ``t_s`` (s) in ``frame``."""
    sec = int(np.floor(t_s))
    nsec = min(round((t_s - sec) * 1e9), 999_999_999)
    fields = ts.types["builtin_interfaces/msg/Time"].__dataclass_fields__
    stamp = make_message(ts, "builtin_interfaces/msg/Time", sec=sec,
                         **({"nanosec": nsec} if "nanosec" in fields else {"nsec": nsec}))
    return make_message(ts, "std_msgs/msg/Header", stamp=stamp, frame_id=frame)


def point_cloud2_message(ts, pts: np.ndarray, t_s: float, frame: str) -> Any:
    """A ``sensor_msgs/msg/PointCloud2`` of the points ``pts`` (K, 3), m, as float32 x y z."""
    pf = [make_message(ts, "sensor_msgs/msg/PointField", name=s, offset=4 * j, datatype=7, count=1)
          for j, s in enumerate("xyz")]
    data = np.ascontiguousarray(pts, dtype="<f4").view(np.uint8).reshape(-1)
    return make_message(ts, POINT_CLOUD2, header=make_header(ts, t_s, frame), height=1,
                        width=int(pts.shape[0]), fields=pf, is_bigendian=False, point_step=12,
                        row_step=12 * int(pts.shape[0]), data=data, is_dense=True)


def _pose_msg(ts, t_s: float, frame: str, p: np.ndarray, q: np.ndarray) -> Any:
    position = make_message(ts, "geometry_msgs/msg/Point", x=p[0], y=p[1], z=p[2])
    orientation = make_message(ts, "geometry_msgs/msg/Quaternion", x=q[0], y=q[1], z=q[2],
                               w=q[3])
    pose = make_message(ts, "geometry_msgs/msg/Pose", position=position,
                        orientation=orientation)
    return make_message(ts, POSE_STAMPED, header=make_header(ts, t_s, frame), pose=pose)


def _marker_array(ts, pts: np.ndarray, t_s: float, frame: str) -> Any:
    header = make_header(ts, t_s, frame)
    ident = make_message(ts, "geometry_msgs/msg/Quaternion", w=1.0)
    point = "geometry_msgs/msg/Point"
    markers = [make_message(ts, MARKER, header=header, ns="envelope", id=j, type=2, action=0,
                            pose=make_message(ts, "geometry_msgs/msg/Pose", orientation=ident,
                                              position=make_message(ts, point, x=x, y=y, z=z)))
               for j, (x, y, z) in enumerate(pts.tolist())]
    return make_message(ts, MARKER_ARRAY, markers=markers)


def write_mocap_bag(run: MocapRun, path: str | os.PathLike[str], *,
                    topics: BagTopics = DEFAULT_TOPICS, marker_type: str = POINT_CLOUD2,
                    frame_id: str = "world", t0_s: float = 100.0,
                    pickup_cloud: np.ndarray | None = None, overwrite: bool = False) -> Path:
    """Write a run into a bag: tool (and object) PoseStamped, markers, pickup cloud.

    Parameters
    ----------
    run : MocapRun
        The run; frame ``i`` is stamped ``t0_s + t[i]`` (header and bag time).
    path : str or os.PathLike
        ``*.mcap`` or ``*.db3`` (a rosbag2 folder) or ``*.bag`` (ROS 1 file).
    topics : BagTopics
        ``pose``, ``markers``, ``object`` and ``pickup_cloud`` names are used (TF and
        joint states are not written).
    marker_type : {POINT_CLOUD2, MARKER_ARRAY}
        Message type of the envelope markers.
    frame_id : str
        Frame of every message.
    t0_s : float
        Time of the first frame, s.
    pickup_cloud : ndarray, shape (K, 3), optional
        Written once on ``topics.pickup_cloud`` at the first frame.
    overwrite : bool
        Replace an existing bag.

    Returns
    -------
    Path
    """
    out = Path(path)
    kind = out.suffix.lower()
    if kind not in BAG_SUFFIXES:
        raise ValidationError(f"bag {out}: the name must end in {', '.join(BAG_SUFFIXES)}",
                              field="path")
    if marker_type not in (POINT_CLOUD2, MARKER_ARRAY):
        raise ValidationError(f"marker_type {marker_type!r}; valid: {POINT_CLOUD2}, "
                              f"{MARKER_ARRAY}", field="marker_type")
    if out.exists() and not overwrite:
        raise ValidationError(f"{out} exists; pass overwrite=True to replace it", field="path")
    ros1 = kind == ".bag"
    ts = _typestore(ros1)
    encode: Callable[[Any, str], bytes] = ts.serialize_ros1 if ros1 else ts.serialize_cdr
    t = run.t + t0_s
    tmp = make_temp_dir(out)
    try:
        bag = tmp / out.name
        if ros1:
            from rosbags.rosbag1 import Writer as Writer1

            writer = Writer1(bag)
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer

            plugin = StoragePlugin.MCAP if kind == ".mcap" else StoragePlugin.SQLITE3
            writer = Writer(bag, version=9, storage_plugin=plugin)
        with writer:
            def conn(topic: str, msgtype: str):
                return writer.add_connection(topic, msgtype, typestore=ts)

            c_pose = conn(topics.pose, POSE_STAMPED)
            c_mark = conn(topics.markers, marker_type)
            c_obj = conn(topics.object, POSE_STAMPED) if topics.object else None
            make_markers = point_cloud2_message if marker_type == POINT_CLOUD2 else _marker_array
            if pickup_cloud is not None and topics.pickup_cloud:
                c_pick = conn(topics.pickup_cloud, POINT_CLOUD2)
                writer.write(c_pick, round(float(t[0]) * 1e9),
                             encode(point_cloud2_message(ts, np.asarray(pickup_cloud), t[0],
                                                         frame_id), POINT_CLOUD2))
            ident = np.array([0.0, 0.0, 0.0, 1.0])
            for i in range(run.n_frames):
                ns = round(float(t[i]) * 1e9)
                writer.write(c_pose, ns, encode(_pose_msg(ts, t[i], frame_id, run.tool_pos[i],
                                                          run.tool_quat_xyzw[i]), POSE_STAMPED))
                writer.write(c_mark, ns, encode(make_markers(ts, run.markers(i), t[i], frame_id),
                                                marker_type))
                if c_obj is not None:
                    writer.write(c_obj, ns, encode(_pose_msg(ts, t[i], frame_id,
                                                             run.object_pos[i], ident),
                                                   POSE_STAMPED))
        replace_dir(bag, out) if not ros1 else bag.replace(out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    logger.info("wrote run %s to %s (%s, %d frames)", run.name, out, BAG_SUFFIXES[kind],
                run.n_frames)
    return out


def topics_from_options(options: Mapping[str, Any]) -> BagTopics:
    """A :class:`BagTopics` from a mapping of its fields (None values use defaults)."""
    clean = {k: v for k, v in options.items() if v is not None}
    unknown = sorted(set(clean) - set(BagTopics.__dataclass_fields__))
    if unknown:
        raise ValidationError(f"unknown topic option(s) {', '.join(unknown)}; valid: "
                              f"{', '.join(BagTopics.__dataclass_fields__)}")
    return BagTopics(**clean)
