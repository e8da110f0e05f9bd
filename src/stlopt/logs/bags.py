"""ROS bags without a ROS installation: ROS 2 (MCAP and SQLite rosbag2, a bag directory or
its one file) and ROS 1 (``.bag``), read with ``rosbags`` (the ``logs`` extra).

A channel is a numeric field of a topic's messages, each channel with its own time
stamps (the bag's receive times, ``log_time``). A specification names channels with
identifiers, so a field is reached two ways:

- explicitly, ``fields={"x": "/robot/odom.pose.pose.position.x"}`` (``--channel
  x=/robot/odom.pose.pose.position.x``): the topic up to the first ``.`` (ROS names have
  no dots), then the field path; an index reaches into an array (``ranges.0``);
- by its derived name, the topic's segments joined by ``_``, two underscores, then the
  field path joined by ``_``: ``robot_odom__pose_pose_position_x``.

Times are seconds after the first message of the channels read (the bag's own nanosecond
integers are subtracted exactly); ``origin`` is that first time in seconds since the epoch.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import TraceError, UnknownChannelError, did_you_mean

if TYPE_CHECKING:
    from rosbags.highlevel import AnyReader

__all__ = ["BAG_SUFFIXES", "is_bag", "channel_name", "read_bag", "bag_channels"]

BAG_SUFFIXES = (".mcap", ".db3", ".bag")


def is_bag(path: str | Path) -> bool:
    """A bag file, or a rosbag2 directory (one with a ``metadata.yaml``)."""
    p = Path(path)
    return p.suffix in BAG_SUFFIXES or (p.is_dir() and (p / "metadata.yaml").is_file())


def channel_name(topic: str, field: str) -> str:
    """The identifier a specification uses for ``field`` of ``topic``."""
    def ident(text: str) -> str:
        return re.sub(r"[^A-Za-z0-9_]", "_", text)

    parts = [ident(s) for s in topic.strip("/").split("/") if s]
    name = "_".join(parts) + "__" + "_".join(ident(s) for s in field.split("."))
    return name if re.match(r"[A-Za-z_]", name) else "_" + name


def _leaves(msg: object, prefix: str = "") -> Iterable[tuple[str, object]]:
    """``(field path, value)`` of every scalar in a message (nested messages walked,
    small numeric arrays by index)."""
    fields = getattr(msg, "__dataclass_fields__", None)
    if fields is None:
        return
    for name in fields:
        if name == "__msgtype__":
            continue
        value = getattr(msg, name)
        path = f"{prefix}{name}"
        if hasattr(value, "__dataclass_fields__"):
            yield from _leaves(value, path + ".")
        elif isinstance(value, np.ndarray) and value.ndim == 1 and value.size <= 64:
            for i, v in enumerate(value):
                yield f"{path}.{i}", v
        else:
            yield path, value


def _is_number(v: object) -> bool:
    return isinstance(v, int | float | np.integer | np.floating | bool | np.bool_)


def _get(msg: object, path: str) -> object:
    value = msg
    for part in path.split("."):
        if isinstance(value, np.ndarray | list | tuple) and part.isdigit():
            value = value[int(part)]
        else:
            value = getattr(value, part)
    return value


def _open(path: Path) -> AnyReader:
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise TraceError(f"{path}: reading bags needs rosbags: pip install 'stlopt[logs]'"
                         ) from None
    if path.suffix == ".bag":
        store = get_typestore(Stores.ROS1_NOETIC)
    else:
        store = get_typestore(Stores.ROS2_HUMBLE)
    return AnyReader([path], default_typestore=store)


def _mcap_prefix(path: Path) -> str:
    """Where an MCAP file stops being readable: how many messages its records hold before
    the cut, and the last one's topic and time (a recorder killed mid-write leaves every
    chunk it finished)."""
    files = [path] if path.suffix == ".mcap" else sorted(path.glob("*.mcap"))
    if not files:
        return ""
    try:
        from mcap.reader import NonSeekingReader
    except ImportError:
        return ""
    count, last = 0, None
    with files[0].open("rb") as fh:
        try:
            reader = NonSeekingReader(fh, validate_crcs=False)
            for _, channel, message in reader.iter_messages(log_time_order=False):
                count, last = count + 1, (channel.topic, message.log_time)
        except Exception:  # the cut: what was read before it is the answer
            pass
    where = f"{files[0].name} ends at byte {files[0].stat().st_size}"
    if last is None:
        return f"; {where}, before any complete message"
    sec, ns = divmod(int(last[1]), 1_000_000_000)
    return (f"; {where}, after {count} complete messages (the last on {last[0]!r} at "
            f"{sec}.{ns:09d} s)")


def _unreadable(path: Path, exc: Exception) -> TraceError:
    return TraceError(f"{path}: not a readable bag ({type(exc).__name__}: {exc}); is it "
                      f"truncated (a recording that was cut off)?{_mcap_prefix(path)}")


def bag_channels(path: str | Path) -> dict[str, tuple[str, str, str]]:
    """Every numeric channel of a bag: derived name -> (topic, field, message type), from
    the first message of each topic."""
    path = Path(path)
    out: dict[str, tuple[str, str, str]] = {}
    try:
        with _open(path) as reader:
            for con in reader.connections:
                for c, _, raw in reader.messages(connections=[con]):
                    msg = reader.deserialize(raw, c.msgtype)
                    for field, value in _leaves(msg):
                        if _is_number(value):
                            out[channel_name(con.topic, field)] = (con.topic, field,
                                                                  con.msgtype)
                    break
    except TraceError:
        raise
    except Exception as exc:
        raise _unreadable(path, exc) from None
    return out


STAMPS = ("log", "header")


def _header_ns(msg: object, path: Path, topic: str, msgtype: str) -> int:
    stamp = getattr(getattr(msg, "header", None), "stamp", None)
    if stamp is None:
        raise TraceError(f"{path}: topic {topic!r} ({msgtype}) has no header stamp; read it "
                         "at the bag's receive times (stamp='log', --stamp log)")
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def read_bag(path: str | Path, names: Iterable[str], *,
             fields: Mapping[str, str] | None = None, stamp: str = "log"
             ) -> tuple[float, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """The channels ``names`` of a bag as ``(origin, {name: (t, values)})``.

    ``fields`` maps a name to ``"/topic.field.path"``; other names are derived names
    (`channel_name`). ``stamp``: the bag's receive times (``"log"``), or each message's
    ``header.stamp`` (``"header"``: when the sensor measured, without the transport's
    latency). A topic or field that is not in the bag, a field that is not a number, and
    two messages of a topic with one time stamp or out of order are errors naming the bag,
    the topic and the message.
    """
    path = Path(path)
    if not path.exists():
        raise TraceError(f"cannot read log file {str(path)!r}: no such file or directory")
    if stamp not in STAMPS:
        raise TraceError(f"stamp must be 'log' or 'header', got {stamp!r}")
    wanted = _wanted(path, names, dict(fields or {}))
    stamps, values = _read_messages(path, wanted, stamp)
    return _channel_arrays(path, wanted, stamps, values, stamp)


def _wanted(path: Path, names: Iterable[str], fields: Mapping[str, str]
            ) -> dict[str, tuple[str, str]]:
    """Each channel's ``(topic, field path)``: mapped in ``fields``, else found by its
    derived name (the bag's channels are listed only when a name needs them)."""
    wanted: dict[str, tuple[str, str]] = {}
    for name in names:
        if name in fields:
            spec = fields[name]
            topic, dot, field = spec.partition(".")
            if not (topic.startswith("/") and dot and field):
                raise TraceError(f"channel {name!r}: {spec!r} is not /topic.field (a topic, "
                                 "a dot, then the field path: /odom.pose.pose.position.x)")
            wanted[name] = (topic, field)
    derived: dict[str, tuple[str, str, str]] | None = None
    for name in names:
        if name in wanted:
            continue
        if derived is None:
            derived = bag_channels(path)
        if name not in derived:
            raise UnknownChannelError(
                f"{path}: no channel {name!r}{did_you_mean(name, list(derived))}; a bag's "
                "channels are TOPIC__FIELD names (robot_odom__pose_pose_position_x) or "
                f"mapped with fields= / --channel; this bag has {', '.join(sorted(derived))}")
        wanted[name] = derived[name][:2]
    if not wanted:
        raise TraceError(f"{path}: no channel to read (the specification names none); a "
                         "bag has no time base without one")
    return wanted


def _read_messages(path: Path, wanted: Mapping[str, tuple[str, str]], stamp: str
                   ) -> tuple[dict[str, list[int]], dict[str, list[float]]]:
    """One pass over the bag's messages of the wanted topics: each channel's time stamps
    (ns) and values. A missing topic or field, or a field that is not a number, is an
    error naming it; anything else the reader raises means the bag is unreadable."""
    by_topic: dict[str, list[str]] = {}
    for name, (topic, _) in wanted.items():
        by_topic.setdefault(topic, []).append(name)
    stamps: dict[str, list[int]] = {n: [] for n in wanted}
    values: dict[str, list[float]] = {n: [] for n in wanted}
    try:
        with _open(path) as reader:
            topics = {c.topic: c for c in reader.connections}
            for topic in by_topic:
                if topic not in topics:
                    raise TraceError(f"{path}: no topic {topic!r}"
                                     f"{did_you_mean(topic, list(topics))}; its topics are "
                                     f"{', '.join(sorted(topics))}")
            cons = [c for c in reader.connections if c.topic in by_topic]
            count = dict.fromkeys(by_topic, 0)
            for con, t_ns, raw in reader.messages(connections=cons):
                msg = reader.deserialize(raw, con.msgtype)
                i = count[con.topic]
                count[con.topic] += 1
                if stamp == "header":
                    t_ns = _header_ns(msg, path, con.topic, con.msgtype)
                for name in by_topic[con.topic]:
                    field = wanted[name][1]
                    try:
                        v = _get(msg, field)
                    except (AttributeError, IndexError):
                        have = [f for f, x in _leaves(msg) if _is_number(x)]
                        raise TraceError(
                            f"{path}: topic {con.topic!r} ({con.msgtype}) has no field "
                            f"{field!r}{did_you_mean(field, have)}; its numeric fields are "
                            f"{', '.join(have)}") from None
                    if not _is_number(v):
                        raise TraceError(f"{path}: topic {con.topic!r}, message {i}: field "
                                         f"{field!r} is {type(v).__name__}, not a number")
                    stamps[name].append(int(t_ns))
                    values[name].append(float(v))
    except TraceError:
        raise
    except Exception as exc:
        raise _unreadable(path, exc) from None
    return stamps, values


def _channel_arrays(path: Path, wanted: Mapping[str, tuple[str, str]],
                    stamps: Mapping[str, list[int]], values: Mapping[str, list[float]],
                    stamp: str) -> tuple[float, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """``(origin, {name: (t, values)})``, times in seconds from the earliest stamp of
    any channel (int64 nanoseconds until then: epoch seconds in a float lose them);
    stamps that do not increase and values that are not finite are errors."""
    for name, (topic, _) in wanted.items():
        if not stamps[name]:
            raise TraceError(f"{path}: topic {topic!r} has no messages")
    origin_ns = min(s[0] for s in stamps.values())
    out = {}
    for name, (topic, field) in wanted.items():
        t_ns = np.asarray(stamps[name], dtype=np.int64)
        steps = np.diff(t_ns)
        if (steps <= 0).any():
            i = int(np.argmax(steps <= 0)) + 1
            how = "the time stamp of" if steps[i - 1] == 0 else "a time stamp before that of"
            raise TraceError(f"{path}: topic {topic!r}: message {i} has {how} message "
                             f"{i - 1} ({t_ns[i] / 1e9:.9f} s, {stamp} time); a channel's "
                             "time stamps must be strictly increasing")
        v = np.asarray(values[name])
        bad = ~np.isfinite(v)
        if bad.any():
            i = int(np.argmax(bad))
            raise TraceError(f"{path}: topic {topic!r}, message {i}: field {field!r} is "
                             f"{v[i]}; values must be finite")
        out[name] = ((t_ns - origin_ns) / 1e9, v)
    return origin_ns / 1e9, out
