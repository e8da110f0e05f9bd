"""ROS bags (`stlopt.logs.bags`), written here with rosbags and mcap-ros2-support: ROS 2
in SQLite and MCAP storage (a rosbag2 directory, and a bare .mcap), ROS 1. The channels
read must be the messages' fields at the bag's stamps, and the dense value on them the
one computed by hand from those samples."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from stlopt.errors import TraceError, UnknownChannelError
from stlopt.logs import Log, evaluate_file
from stlopt.logs.bags import bag_channels, channel_name, read_bag

rosbags = pytest.importorskip("rosbags")
from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin  # noqa: E402
from rosbags.rosbag2 import Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

T0 = 1_700_000_000_000_000_000  # ns: epoch stamps, as a robot records them
POSE_T = [T0 + i * 100_000_000 for i in range(6)]  # 10 Hz
SPEED_T = [T0 + 30_000_000 + i * 70_000_000 for i in range(8)]  # ~14 Hz, offset


def _pose_x(i):
    return [0.0, 1.0, 3.0, 2.0, -1.0, 0.5][i]


def _write_ros2(path: Path, storage) -> Path:
    ts = get_typestore(Stores.ROS2_HUMBLE)
    pose, point, quat = (ts.types[f"geometry_msgs/msg/{n}"] for n in ("Pose", "Point",
                                                                      "Quaternion"))
    f64 = ts.types["std_msgs/msg/Float64"]
    with Writer2(path, version=8, storage_plugin=storage) as w:
        c1 = w.add_connection("/robot/pose", pose.__msgtype__, typestore=ts)
        c2 = w.add_connection("/speed", f64.__msgtype__, typestore=ts)
        events = [(t, 1, i) for i, t in enumerate(POSE_T)] + [(t, 2, i) for i, t in
                                                                enumerate(SPEED_T)]
        for t, which, i in sorted(events):
            if which == 1:
                msg = pose(position=point(x=_pose_x(i), y=2.0 * i, z=0.0),
                           orientation=quat(x=0.0, y=0.0, z=0.0, w=1.0))
                w.write(c1, t, ts.serialize_cdr(msg, pose.__msgtype__))
            else:
                w.write(c2, t, ts.serialize_cdr(f64(data=0.25 * i), f64.__msgtype__))
    return path


def _write_ros1(path: Path) -> Path:
    ts = get_typestore(Stores.ROS1_NOETIC)
    pose, point, quat = (ts.types[f"geometry_msgs/msg/{n}"] for n in ("Pose", "Point",
                                                                      "Quaternion"))
    with Writer1(path) as w:
        c = w.add_connection("/robot/pose", pose.__msgtype__, typestore=ts)
        for i, t in enumerate(POSE_T):
            msg = pose(position=point(x=_pose_x(i), y=2.0 * i, z=0.0),
                       orientation=quat(x=0.0, y=0.0, z=0.0, w=1.0))
            w.write(c, t, ts.serialize_ros1(msg, pose.__msgtype__))
    return path


def _write_mcap(path: Path, stamps=None, chunk_size=1 << 20) -> Path:
    from mcap_ros2.writer import Writer

    with path.open("wb") as fh:
        w = Writer(fh, chunk_size=chunk_size)
        schema = w.register_msgdef("geometry_msgs/msg/Point", "float64 x\nfloat64 y\nfloat64 z")
        for i, t in enumerate(stamps or POSE_T):
            w.write_message(topic="/robot/pose", schema=schema,
                            message={"x": _pose_x(i % 6), "y": 2.0 * i, "z": 0.0},
                            log_time=t, publish_time=t)
        w.finish()
    return path


def test_channel_names():
    assert channel_name("/robot/pose", "position.x") == "robot_pose__position_x"
    assert channel_name("/scan", "ranges.3") == "scan__ranges_3"
    assert channel_name("/2d/odom", "x") == "_2d_odom__x"


@pytest.mark.parametrize("kind", ["sqlite", "mcap-dir", "mcap-file", "db3-file"])
def test_ros2_bags(tmp_path, kind):
    storage = StoragePlugin.MCAP if kind.startswith("mcap") else StoragePlugin.SQLITE3
    bag = _write_ros2(tmp_path / "bag", storage)
    if kind.endswith("file"):
        bag = next(bag.glob("*.mcap" if kind.startswith("mcap") else "*.db3"))
    origin, ch = read_bag(bag, ["x", "speed__data"],
                          fields={"x": "/robot/pose.position.x"})
    assert origin == T0 / 1e9
    t, v = ch["x"]
    np.testing.assert_allclose(t, [0.0, 0.1, 0.2, 0.3, 0.4, 0.5], atol=1e-12)
    np.testing.assert_array_equal(v, [_pose_x(i) for i in range(6)])
    ts, vs = ch["speed__data"]
    np.testing.assert_allclose(ts, 0.03 + 0.07 * np.arange(8), atol=1e-12)
    np.testing.assert_array_equal(vs, 0.25 * np.arange(8))
    assert bag_channels(bag)["robot_pose__position_y"] == ("/robot/pose", "position.y",
                                                           "geometry_msgs/msg/Pose")
    # hold, by hand: x = 0, 1, 3, 2, -1, 0.5 at 0, .1, ..., .5; G[0,0.3] x > -0.5 at the
    # common start (0.03, where speed begins): [0.03, 0.33] holds 0, 1, 3, 2 -> 0 + 0.5
    log = Log.read(bag, names=["x", "speed__data"], fields={"x": "/robot/pose.position.x"})
    assert log.robustness("G[0,0.3] x > -0.5 & speed__data < 5") == 0.5
    # x - 4 * speed at 0.35: x = 2 (held from 0.3), speed = 1 (held from 0.31)
    assert log.robustness("x - 4 * speed__data > 0", at=T0 / 1e9 + 0.35) == -2.0
    r = evaluate_file("F[0,0.2] robot_pose__position_x > 2", bag)  # hold by default
    assert r.interpolation == "hold" and r.robustness == 1.0  # max over [0, .2] is 3
    lin = evaluate_file("F[0,0.05] robot_pose__position_x > 2", bag, interpolation="linear")
    assert lin.robustness == pytest.approx(-1.5)  # x(0.05) = 0.5 on the line 0 -> 1


def test_ros1_and_bare_mcap(tmp_path):
    for bag in (_write_ros1(tmp_path / "r1.bag"), _write_mcap(tmp_path / "p.mcap")):
        name = "robot_pose__position_x" if bag.suffix == ".bag" else "robot_pose__x"
        origin, ch = read_bag(bag, [name])
        assert origin == T0 / 1e9
        np.testing.assert_array_equal(ch[name][1], [_pose_x(i) for i in range(6)])
        r = evaluate_file(f"G[0,0.5] {name} > -2", bag)
        assert r.robustness == 1.0 and r.min == 1.0  # min of x is -1 on [0.4, 0.5)


def test_bad_bags_say_file_topic_and_message(tmp_path):
    bag = _write_ros2(tmp_path / "bag", StoragePlugin.MCAP)
    with pytest.raises(TraceError, match=r"bag: no topic '/robot/pos'.*did you mean "
                                         r"'/robot/pose'"):
        read_bag(bag, ["x"], fields={"x": "/robot/pos.position.x"})
    with pytest.raises(TraceError, match=r"topic '/robot/pose' \(geometry_msgs/msg/Pose\) "
                                         r"has no field 'position.w'.*orientation.w"):
        read_bag(bag, ["x"], fields={"x": "/robot/pose.position.w"})
    with pytest.raises(TraceError, match=r"'/robot/pose', message 0: field 'position' is "
                                         r"geometry_msgs__msg__Point, not a number"):
        read_bag(bag, ["x"], fields={"x": "/robot/pose.position"})
    with pytest.raises(UnknownChannelError, match=r"no channel 'robot_pose__position_q'.*"
                                                  r"did you mean"):
        read_bag(bag, ["robot_pose__position_q"])
    with pytest.raises(TraceError, match=r"is not /topic\.field"):
        read_bag(bag, ["x"], fields={"x": "robot.x"})
    dup = _write_mcap(tmp_path / "dup.mcap", [*POSE_T[:3], POSE_T[2], *POSE_T[4:]])
    with pytest.raises(TraceError, match=r"dup\.mcap: topic '/robot/pose': message 3 has "
                                         r"the time stamp of message 2"):
        read_bag(dup, ["robot_pose__x"])
    whole = _write_mcap(tmp_path / "whole.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(whole[: len(whole) // 2])
    with pytest.raises(TraceError, match=r"cut\.mcap: not a readable bag.*truncated.*cut\.mcap "
                                         r"ends at byte \d+, after 6 complete messages"):
        read_bag(cut, ["robot_pose__x"])
    # (the half of that file holds its one chunk: the cut is in the summary after it)
    # a long recording cut off: the messages of the chunks it finished, and where it stops
    many = _write_mcap(tmp_path / "long.mcap", [T0 + i * 10**7 for i in range(3000)],
                       chunk_size=4096)  # many chunks, as a long recording has
    data = many.read_bytes()
    (tmp_path / "longcut.mcap").write_bytes(data[: len(data) * 2 // 3])
    with pytest.raises(TraceError) as info:
        read_bag(tmp_path / "longcut.mcap", ["robot_pose__x"])
    found = re.search(r"longcut\.mcap ends at byte (\d+), after (\d+) complete messages "
                      r"\(the last on '/robot/pose' at (\d+)\.(\d{9}) s\)", str(info.value))
    assert found, info.value
    size, count, sec, ns = map(int, found.groups())
    assert size == len(data) * 2 // 3 and 0 < count < 3000
    assert sec * 10**9 + ns == T0 + (count - 1) * 10**7  # messages are written in order
    with pytest.raises(TraceError, match="no such file"):
        read_bag(tmp_path / "none.mcap", ["x"])


def _write_stamped(path: Path, header_ns: list[int], log_ns: list[int]) -> Path:
    ts = get_typestore(Stores.ROS2_HUMBLE)
    ps, pt, hdr, tm = (ts.types[n] for n in ("geometry_msgs/msg/PointStamped",
                                             "geometry_msgs/msg/Point", "std_msgs/msg/Header",
                                             "builtin_interfaces/msg/Time"))
    with Writer2(path, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/tip", ps.__msgtype__, typestore=ts)
        for i, (h, t) in enumerate(zip(header_ns, log_ns, strict=True)):
            stamp = tm(sec=h // 10**9, nanosec=h % 10**9)
            msg = ps(header=hdr(stamp=stamp, frame_id="base"),
                     point=pt(x=float(i), y=0.0, z=0.0))
            w.write(c, t, ts.serialize_cdr(msg, ps.__msgtype__))
    return path


def test_header_stamps(tmp_path):
    measured = [T0 + i * 100_000_000 for i in range(5)]
    received = [t + 7_000_000 + (i % 2) * 20_000_000 for i, t in enumerate(measured)]
    bag = _write_stamped(tmp_path / "stamped", measured, received)
    origin, ch = read_bag(bag, ["tip__point_x"])
    np.testing.assert_allclose(ch["tip__point_x"][0], [0.0, 0.12, 0.2, 0.32, 0.4],
                               atol=1e-12)  # receive times, with the latency's jitter
    assert origin == (T0 + 7_000_000) / 1e9
    origin, ch = read_bag(bag, ["tip__point_x"], stamp="header")
    assert origin == T0 / 1e9
    np.testing.assert_allclose(ch["tip__point_x"][0], 0.1 * np.arange(5), atol=1e-12)
    assert evaluate_file("F[0,0.1] tip__point_x > 0.5", bag, stamp="header").robustness == 0.5
    assert bag_channels(bag)["tip__header_stamp_sec"][1] == "header.stamp.sec"
    back = _write_stamped(tmp_path / "back", [measured[0], measured[2], measured[1]],
                          received[:3])
    with pytest.raises(TraceError, match=r"back: topic '/tip': message 2 has a time stamp "
                                         r"before that of message 1 .*header time"):
        read_bag(back, ["tip__point_x"], stamp="header")
    plain = _write_ros2(tmp_path / "plain", StoragePlugin.MCAP)
    with pytest.raises(TraceError, match=r"'/speed' \(std_msgs/msg/Float64\) has no header"):
        read_bag(plain, ["speed__data"], stamp="header")
