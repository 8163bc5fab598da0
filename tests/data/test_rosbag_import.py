"""ROS bag import: bags written with rosbags itself, read back and compared to ground truth."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fosplan.data.mocap import read_mocap_run
from fosplan.data.mocap.build import RunInfo, write_mocap_run
from fosplan.data.pointcloud import read_point_cloud
from fosplan.data.rosbag_import import (
    MARKER_ARRAY,
    POINT_CLOUD2,
    BagTopics,
    import_rosbag,
    write_mocap_bag,
)
from fosplan.errors import FileFormatError, ValidationError
from fosplan.perception.mocap import mocap_curvature_series

logger = logging.getLogger(__name__)

TOPICS = BagTopics(object="/object/pose", pickup_cloud="/pickup/points")


def _max_errors(a, b) -> dict[str, float]:
    return {k: float(np.max(np.abs(getattr(a, k) - getattr(b, k))))
            for k in ("t", "tool_pos", "object_pos", "marker_xyz", "suction_cup_pos0")}


@pytest.mark.parametrize(("suffix", "markers"), [(".mcap", POINT_CLOUD2),
                                                 (".db3", MARKER_ARRAY),
                                                 (".bag", POINT_CLOUD2)])
def test_synthetic_round_trip(synthetic_mocap, tmp_path, suffix, markers):
    run = synthetic_mocap.run(n=240, rng=np.random.default_rng(10))
    cloud = run.markers(0)
    bag = write_mocap_bag(run, tmp_path / f"run{suffix}", topics=TOPICS, marker_type=markers,
                          pickup_cloud=cloud)
    got = import_rosbag(bag, synthetic_mocap.info(), TOPICS,
                        cup_offset_m=tuple(synthetic_mocap.cup_tool))
    back = got.run
    err = _max_errors(back, run)
    logger.info("bag round trip %s/%s: max errors %s", suffix, markers, err)
    # PointCloud2 markers are float32 (|x| < 1 m: < 6e-8 m); poses are float64;
    # stamps are integer nanoseconds
    assert max(err.values()) < 1e-6
    assert np.array_equal(back.marker_offsets, run.marker_offsets)
    angle = (Rotation.from_quat(back.tool_quat_xyzw).inv() * run.tool_rotation()).magnitude()
    assert np.max(angle) < 1e-9
    mid = slice(10, -10)  # away from the filter's end transients (see test_c3d)
    assert np.max(np.abs(back.tool_vel[mid] - run.tool_vel[mid])) < 1e-3
    assert np.max(np.abs(back.tool_acc[mid, :3] - run.tool_acc[mid, :3])) < 2e-2
    # the pickup cloud goes beside the run as a PLY named in the metadata
    assert back.metadata["pickup_cloud"] == "SYNTH.pickup.ply"
    write_mocap_run(back, tmp_path / "runs", point_clouds=got.point_clouds)
    again = read_mocap_run(tmp_path / "runs" / "SYNTH.npz")
    assert np.allclose(read_point_cloud(tmp_path / "runs" / "SYNTH.pickup.ply"), cloud,
                       atol=1e-6)
    a, b = mocap_curvature_series(run), mocap_curvature_series(again)
    assert np.array_equal(a.ok, b.ok) and a.ok.any()
    assert np.nanmax(np.abs(a.theta[a.ok] - b.theta[b.ok])) < 1e-5


def _tf_bag(path: Path, run, *, parent="world", child="tool", extra_child="camera"):
    """A bag of TFMessages (the tool's transform beside another), a JointState and
    PointCloud2 markers stamped half-way between tool frames for some frames."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from fosplan.data.rosbag_import import make_header, make_message, point_cloud2_message

    ts = get_typestore(Stores.ROS2_HUMBLE)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c_tf = w.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=ts)
        c_js = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
        c_mk = w.add_connection("/envelope/markers", POINT_CLOUD2, typestore=ts)
        for i in range(run.n_frames):
            t = 10.0 + float(run.t[i])
            ns = round(t * 1e9)
            trs = []
            for name, p, q in ((child, run.tool_pos[i], run.tool_quat_xyzw[i]),
                               (extra_child, np.zeros(3), np.array([0, 0, 0, 1.0]))):
                trans = make_message(ts, "geometry_msgs/msg/Vector3", x=p[0], y=p[1], z=p[2])
                rot = make_message(ts, "geometry_msgs/msg/Quaternion", x=q[0], y=q[1], z=q[2],
                                   w=q[3])
                tr = make_message(ts, "geometry_msgs/msg/Transform", translation=trans,
                                  rotation=rot)
                trs.append(make_message(ts, "geometry_msgs/msg/TransformStamped",
                                        header=make_header(ts, t, parent), child_frame_id=name,
                                        transform=tr))
            tf = make_message(ts, "tf2_msgs/msg/TFMessage", transforms=trs)
            w.write(c_tf, ns, ts.serialize_cdr(tf, "tf2_msgs/msg/TFMessage"))
            js = make_message(ts, "sensor_msgs/msg/JointState", header=make_header(ts, t, ""),
                              name=["j1", "j2"], position=np.array([t, 2 * t]),
                              velocity=np.zeros(0), effort=np.zeros(0))
            w.write(c_js, ns, ts.serialize_cdr(js, "sensor_msgs/msg/JointState"))
            if i % 2 == 0:  # markers at half the rate, 1 ms late
                tm = t + 1e-3
                w.write(c_mk, round(tm * 1e9), ts.serialize_cdr(
                    point_cloud2_message(ts, run.markers(i), tm, parent), POINT_CLOUD2))


def test_tf_topic_joint_states_and_resampling(synthetic_mocap, tmp_path):
    run = synthetic_mocap.run(n=120, rng=np.random.default_rng(11), occlude=0.0)
    _tf_bag(tmp_path / "tf.mcap", run)
    topics = BagTopics(pose="/tf", tf_parent="world", tf_child="/tool",
                       joint_states="/joint_states")
    got = import_rosbag(tmp_path / "tf.mcap", synthetic_mocap.info(), topics)
    back = got.run
    assert np.max(np.abs(back.tool_pos - run.tool_pos)) < 1e-12
    # markers come every other frame: those frames get them, the others none
    counts = back.marker_counts
    assert np.all(counts[::2] == 36) and np.all(counts[1::2] == 0)
    assert np.allclose(back.markers(4), run.markers(4), atol=1e-6)
    # joint positions interpolated onto the tool frames (they are the stamps)
    jp = got.extra_arrays["joint_position"]
    assert np.allclose(jp[:, 0], 10.0 + run.t, atol=1e-6)
    assert back.metadata["import"]["joint_names"] == ("j1", "j2")
    with pytest.raises(ValidationError, match="TFMessage: name the tool pose's parent"):
        import_rosbag(tmp_path / "tf.mcap", synthetic_mocap.info(), BagTopics(pose="/tf"))
    with pytest.raises(FileFormatError, match="no tool pose with parent 'world' and child 'x'"):
        import_rosbag(tmp_path / "tf.mcap", synthetic_mocap.info(),
                      BagTopics(pose="/tf", tf_parent="world", tf_child="x"))


def test_missing_topic_lists_the_topics(synthetic_mocap, tmp_path):
    run = synthetic_mocap.run(n=24, rng=np.random.default_rng(12))
    bag = write_mocap_bag(run, tmp_path / "r.mcap")
    with pytest.raises(FileFormatError, match=r"no topic '/mocap/markers' for the envelope "
                       r"markers; the bag holds /envelope/markers \(sensor_msgs/msg/PointCloud2"
                       r"\), /tool/pose \(geometry_msgs/msg/PoseStamped\)"):
        import_rosbag(bag, synthetic_mocap.info(), BagTopics(markers="/mocap/markers"))
    with pytest.raises(FileFormatError, match="has type sensor_msgs/msg/PointCloud2; expected"):
        import_rosbag(bag, synthetic_mocap.info(), BagTopics(pose="/envelope/markers"))
    with pytest.raises(FileFormatError, match="not a rosbag2 bag"):
        import_rosbag(tmp_path, synthetic_mocap.info())
    with pytest.raises(ValidationError, match="exists"):
        write_mocap_bag(run, bag)


def test_real_run_round_trip(tmp_path, mocap_dir):
    orig = read_mocap_run(mocap_dir / "HHMHL.npz")
    bag = write_mocap_bag(orig, tmp_path / "HHMHL.mcap", topics=BagTopics(object="/object"))
    back = import_rosbag(bag, RunInfo.from_mapping(dict(orig.metadata)),
                         BagTopics(object="/object"),
                         cup_offset_m=tuple(orig.suction_cup_in_tool_frame())).run
    err = _max_errors(back, orig)
    logger.info("real run bag round trip: max errors %s", err)
    assert max(err.values()) < 1e-6
    assert np.array_equal(back.marker_offsets, orig.marker_offsets)
    a, b = mocap_curvature_series(orig), mocap_curvature_series(back)
    assert np.array_equal(a.ok, b.ok)
    assert np.nanmax(np.abs(a.theta[a.ok] - b.theta[b.ok])) < 1e-4
