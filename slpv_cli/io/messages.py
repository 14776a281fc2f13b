"""Shared value types of the message-log readers (MCAP, ROS 1 bag, ROS 2 bag) and the signal paths.

A signal path names one numeric field of one topic: ``"/topic.field.sub[index]"`` — the topic is
everything before the first ``.``, then dotted field names, each optionally indexed:
``/imu.angular_velocity.z``, ``/joint_states.position[2]``, ``/cmd.data``, ``AAA.data``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from slpv_cli.errors import ConfigError, LogError

# the array types of every reader and writer
F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
I32 = npt.NDArray[np.int32]
U8 = npt.NDArray[np.uint8]
B8 = npt.NDArray[np.bool_]

NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")  # a field name (ROS, or a JSON key usable in a path)
_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


@dataclass(frozen=True)
class SignalPath:
    """One numeric field of one topic; `fields` holds names (str) and array indices (int)."""

    topic: str
    fields: tuple[str | int, ...]

    def __str__(self) -> str:
        return f"{self.topic}.{fields_text(self.fields)}"


def parse_fields(text: str) -> tuple[str | int, ...] | None:
    """The one grammar of field paths: ``a.b[2].c`` → ("a", "b", 2, "c"); None if malformed."""
    out: list[str | int] = []
    for part in text.split("."):
        m = _PART.match(part)
        if not m:
            return None
        out += [m.group(1), *(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))]
    return tuple(out)


def fields_text(fields: tuple[str | int, ...]) -> str:
    """The inverse of `parse_fields`: ("a", "b", 2, "c") → ``a.b[2].c``."""
    return "".join(f"[{f}]" if isinstance(f, int) else f".{f}" for f in fields).lstrip(".")


def parse_signal_path(text: str, key: str = "signals") -> SignalPath:
    """Parse ``/topic.a.b[2]``; raise ConfigError naming `key` when malformed."""
    if "." not in text:
        raise ConfigError(
            f"{key}: '{text}' is not a signal path: expected '/topic.field' such as "
            "'/imu.angular_velocity.z' or '/joint_states.position[2]'"
        )
    topic, rest = text.split(".", 1)
    if not topic:
        raise ConfigError(f"{key}: '{text}': empty topic name")
    fields = parse_fields(rest)
    if fields is None:
        bad = next(p for p in rest.split(".") if not _PART.match(p))
        raise ConfigError(f"{key}: '{text}': '{bad}' is not a field name (optionally [index])")
    return SignalPath(topic=topic, fields=fields)


@dataclass(frozen=True)
class SignalRequest:
    """What to extract: `path`'s values, stamped by `time` = "log", "header" or a field path of
    the same topic (a field holding seconds, or a builtin_interfaces/Time / ROS 1 time)."""

    name: str  # "u", "y", "truth", "x0", … (a key of the result dict)
    path: SignalPath
    time: str = "log"
    kind: str = "numeric"  # "numeric" → Series.values; "label" (a string field) → Series.labels


@dataclass(frozen=True)
class Series:
    """One extracted signal: time stamps (ns, int64, as logged) and float64 values, in log order
    (sorted by time by the reader)."""

    topic: str
    path: str
    stamps_ns: I64
    values: F64  # empty for kind = "label"
    labels: npt.NDArray[np.str_] | None = None  # for kind = "label"
    notes: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class TopicInfo:
    """What `slpv inspect` shows of one topic (or CSV column)."""

    name: str
    type: str
    count: int
    start_ns: int | None
    end_ns: int | None
    rate_hz: float | None  # from the median interval
    jitter: float | None  # std of the intervals / their median
    numeric_fields: list[str]  # paths one can put in a config (topic included)
    note: str | None = None


@dataclass(frozen=True)
class LogInfo:
    path: str
    format: str  # "mcap", "ros1bag", "ros2bag", "csv"
    start_ns: int | None
    end_ns: int | None
    topics: list[TopicInfo]
    notes: list[str] = field(default_factory=list)
    details: dict[str, object] = field(default_factory=dict)  # compression, storage, profile, ...

    @property
    def duration_s(self) -> float | None:
        if self.start_ns is None or self.end_ns is None:
            return None
        return (self.end_ns - self.start_ns) * 1e-9


def rate_and_jitter(stamps_ns: I64) -> tuple[float | None, float | None]:
    """Rate from the median interval and jitter = std(dt) / median(dt) (stamps sorted first)."""
    if stamps_ns.size < 2:
        return None, None
    dt = np.diff(np.sort(stamps_ns)).astype(np.float64)
    med = float(np.median(dt))
    if med <= 0:
        return None, None
    return 1e9 / med, float(np.std(dt) / med)


# The first bytes that tell the formats apart (one place for every reader and writer).
MCAP_MAGIC = b"\x89MCAP0\r\n"
BAG_MAGIC = b"#ROSBAG V"
SQLITE_MAGIC = b"SQLite format 3\x00"
ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"
LFS_PREFIX = b"version https://git-lfs"  # a Git LFS pointer file in place of the data


def read_head(
    path: Path, size: int = 64, what: str = "the log itself", empty: str = "the file is empty"
) -> bytes:
    """The first `size` bytes of a file; a LogError when it cannot be read, is empty or is a Git
    LFS pointer (standing in for `what`)."""
    try:
        with path.open("rb") as fh:
            head = fh.read(max(size, 256))
    except OSError as err:
        raise LogError(f"{path}: cannot read ({err.strerror or err})") from err
    if not head:
        raise LogError(f"{path}: {empty}")
    if head.startswith(LFS_PREFIX):
        text = head.decode("utf-8", "replace")
        found = [m.group(1) for m in (re.search(r"oid (\S+)", text),) if m]
        found += [f"{m.group(1)} bytes" for m in (re.search(r"size (\d+)", text),) if m]
        extra = f" ({', '.join(found)})" if found else ""
        raise LogError(
            f"{path}: is a Git LFS pointer{extra}, not {what}: fetch the real file "
            "(`git lfs pull`, or download it from the repository's LFS storage)"
        )
    return head[:size]
