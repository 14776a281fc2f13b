"""MCAP reader / writer: values and stamps from known arrays (ROS 2 CDR and JSON, uncompressed,
zstd and lz4 chunks, indexed and unindexed), the fast path against the library path, split
logs, labels, errors, the real files of /work/shared/real_logs (read in place, never written)
and the writer."""

from __future__ import annotations

import json
import struct
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.writer import CompressionType, IndexType, Writer
from mcap_ros2.writer import Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore

from slpv_cli.errors import LogError
from slpv_cli.io.mcap_writer import BatchWriter, float64_payloads, ros2_msgdef, write_mcap
from slpv_cli.io.message_log import inspect_messages, read_messages
from slpv_cli.io.messages import LogInfo, Series, SignalRequest, parse_signal_path
from slpv_cli.io.ros.columns import TopicRead

REAL = Path("/work/shared/real_logs")
DEMO = REAL / "mcap/reductstore__reductstore_agent/demo.mcap"
CARTPOLE = REAL / "mcap/robotics-laboratory__cart-pole/kinda_works.mcap"
WBAG = REAL / "ros2_bag/ros2__rosbag2/mcap_wbag_split5"
BAD = REAL / "bad_inputs"
need_real = pytest.mark.skipif(not REAL.exists(), reason="real logs not available")

TS = get_typestore(Stores.ROS2_HUMBLE)
T0 = 1_700_000_000 * 10**9
N = 400
K = np.arange(N)
LOG_NS = T0 + K * 1_000_000 + (K % 7) * 1_000  # 1 kHz with a little jitter
HDR_NS = T0 - 5 * 10**9 + K * 1_000_000 + 123  # header stamps 5 s earlier
F64_DATA = np.sin(K * 0.01) + K
VEC = np.column_stack([K * 0.5, -K.astype(float), 1.0 / (K + 1)])
POS = np.column_stack([K.astype(float), 2.0 * K, -0.25 * K])
MODE = np.where((K // 50) % 2 == 0, "m1", "m2")
MODE_VAR = np.where((K // 50) % 2 == 0, "a", "bbb")


def req(name: str, path: str, time: str = "log", kind: str = "numeric") -> SignalRequest:
    return SignalRequest(name, parse_signal_path(path), time, kind)


def stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 10**9, "nanosec": ns % 10**9}


def header(k: int, frame: str) -> dict[str, Any]:
    return {"stamp": stamp(int(HDR_NS[k])), "frame_id": frame}


def write_ros2(path: Path, compression: CompressionType, chunk_size: int = 4096) -> Path:
    """All CDR test topics through mcap_ros2's writer (its own CDR encoder)."""
    with path.open("wb") as fh, Ros2Writer(fh, chunk_size=chunk_size, compression=compression) as w:
        sch = {
            t: w.register_msgdef(t, ros2_msgdef(t))
            for t in (
                "std_msgs/msg/Float64",
                "geometry_msgs/msg/Vector3Stamped",
                "sensor_msgs/msg/JointState",
                "std_msgs/msg/String",
            )
        }
        for k in range(N):
            lt = int(LOG_NS[k])

            def put(topic: str, typ: str, msg: dict[str, Any], lt: int = lt) -> None:
                w.write_message(topic, sch[typ], msg, log_time=lt, publish_time=lt)

            put("/f64", "std_msgs/msg/Float64", {"data": float(F64_DATA[k])})
            put(
                "/vec",
                "geometry_msgs/msg/Vector3Stamped",
                {
                    "header": header(k, "base_link"),
                    "vector": dict(zip("xyz", map(float, VEC[k]), strict=True)),
                },
            )
            js = {"name": ["a", "b", "c"], "position": list(map(float, POS[k]))}
            js |= {"velocity": [], "effort": []}
            put("/js", "sensor_msgs/msg/JointState", {"header": header(k, "j"), **js})
            var = {"header": header(k, "f" * (1 + k % 4)), **js}
            put("/js_var", "sensor_msgs/msg/JointState", var)
            put("/mode", "std_msgs/msg/String", {"data": str(MODE[k])})
            put("/mode_var", "std_msgs/msg/String", {"data": str(MODE_VAR[k])})
    return path


def cdr(typ: str, msg: Any, little: bool = True) -> bytes:
    return bytes(TS.serialize_cdr(msg, typ, little_endian=little))


def vec_msg(k: int, frame: str = "base_link") -> Any:
    Header = TS.types["std_msgs/msg/Header"]
    Time = TS.types["builtin_interfaces/msg/Time"]
    V3 = TS.types["geometry_msgs/msg/Vector3"]
    V3S = TS.types["geometry_msgs/msg/Vector3Stamped"]
    ns = int(HDR_NS[k])
    return V3S(
        header=Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=frame),
        vector=V3(x=float(VEC[k, 0]), y=float(VEC[k, 1]), z=float(VEC[k, 2])),
    )


def write_raw(
    path: Path,
    *,
    indexed: bool = True,
    chunked: bool = True,
    little: bool = True,
    compression: CompressionType = CompressionType.ZSTD,
) -> Path:
    """/f64 and /vec through mcap's plain Writer with rosbags-encoded CDR: optionally without
    any summary (unindexed), unchunked, or big-endian."""
    opts: dict[str, Any] = {}
    if not indexed:
        opts = {
            "index_types": IndexType.NONE,
            "repeat_channels": False,
            "repeat_schemas": False,
            "use_statistics": False,
            "use_summary_offsets": False,
        }
    with path.open("wb") as fh:
        w = Writer(fh, chunk_size=2048, compression=compression, use_chunking=chunked, **opts)
        w.start(profile="ros2", library="test")
        s1 = w.register_schema(
            "std_msgs/msg/Float64", "ros2msg", ros2_msgdef("std_msgs/msg/Float64").encode()
        )
        s2 = w.register_schema(
            "geometry_msgs/msg/Vector3Stamped",
            "ros2msg",
            ros2_msgdef("geometry_msgs/msg/Vector3Stamped").encode(),
        )
        c1 = w.register_channel("/f64", "cdr", s1)
        c2 = w.register_channel("/vec", "cdr", s2)
        F = TS.types["std_msgs/msg/Float64"]
        for k in range(N):
            lt = int(LOG_NS[k])
            w.add_message(
                c1, lt, cdr("std_msgs/msg/Float64", F(data=float(F64_DATA[k])), little), lt
            )
            w.add_message(c2, lt, cdr("geometry_msgs/msg/Vector3Stamped", vec_msg(k), little), lt)
        w.finish()
    return path


def write_json(path: Path) -> Path:
    with path.open("wb") as fh:
        w = Writer(fh, chunk_size=2048, compression=CompressionType.ZSTD)
        w.start(profile="", library="test")
        schema = {"type": "object", "properties": {"value": {"type": "number"}}}
        sid = w.register_schema("Sample", "jsonschema", json.dumps(schema).encode())
        c1 = w.register_channel("/js/sample", "json", sid)
        c2 = w.register_channel("/js/free", "json", 0)  # no schema
        for k in range(N):
            lt = int(LOG_NS[k])
            msg = {
                "stamp": stamp(int(HDR_NS[k])),
                "value": float(F64_DATA[k]),
                "t": int(HDR_NS[k]) * 1e-9,
                "name": str(MODE_VAR[k]),
                "nested": {"arr": [k, 2 * k, 3 * k], "flag": bool(k % 2)},
                "t_ns": int(HDR_NS[k]),
            }
            w.add_message(c1, lt, json.dumps(msg).encode(), lt)
            w.add_message(c2, lt, json.dumps({"v": k}).encode(), lt)
        w.finish()
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("mcap")
    return {
        "none": write_ros2(d / "none.mcap", CompressionType.NONE),
        "zstd": write_ros2(d / "zstd.mcap", CompressionType.ZSTD),
        "lz4": write_ros2(d / "lz4.mcap", CompressionType.LZ4),
        "unindexed": write_raw(d / "unindexed.mcap", indexed=False),
        "unchunked": write_raw(d / "unchunked.mcap", indexed=False, chunked=False),
        "unchunked_indexed": write_raw(d / "unchunked_indexed.mcap", chunked=False),
        "big_endian": write_raw(d / "big.mcap", little=False, compression=CompressionType.LZ4),
        "json": write_json(d / "json.mcap"),
    }


ROS2_REQUESTS = [
    req("f64", "/f64.data"),
    req("vx", "/vec.vector.x", "header"),
    req("vz", "/vec.vector.z"),
    req("vy_field", "/vec.vector.y", "header.stamp"),
    req("js2", "/js.position[2]", "header"),
    req("jsv1", "/js_var.position[1]", "header"),
    req("mode", "/mode.data", kind="label"),
    req("mode_var", "/mode_var.data", kind="label"),
    req("f64_label", "/f64.data", kind="label"),
    req("frame", "/js_var.header.frame_id", kind="label"),
]


def check_expected(out: dict[str, Series]) -> None:
    np.testing.assert_array_equal(out["f64"].stamps_ns, LOG_NS)
    np.testing.assert_array_equal(out["f64"].values, F64_DATA)
    for name, col in (("vx", 0), ("vy_field", 1)):
        np.testing.assert_array_equal(out[name].stamps_ns, HDR_NS)
        np.testing.assert_array_equal(out[name].values, VEC[:, col])
    np.testing.assert_array_equal(out["vz"].stamps_ns, LOG_NS)
    np.testing.assert_array_equal(out["vz"].values, VEC[:, 2])
    np.testing.assert_array_equal(out["js2"].values, POS[:, 2])
    np.testing.assert_array_equal(out["jsv1"].values, POS[:, 1])
    np.testing.assert_array_equal(out["jsv1"].stamps_ns, HDR_NS)
    assert out["mode"].labels is not None and list(out["mode"].labels) == list(MODE)
    assert out["mode_var"].labels is not None and list(out["mode_var"].labels) == list(MODE_VAR)
    assert out["mode"].values.size == 0 and out["mode"].values.dtype == np.float64
    assert out["f64_label"].labels is not None
    assert list(out["f64_label"].labels) == [str(float(v)) for v in F64_DATA]
    assert out["frame"].labels is not None
    assert list(out["frame"].labels) == ["f" * (1 + k % 4) for k in range(N)]


def assert_same(a: dict[str, Series], b: dict[str, Series]) -> None:
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k].stamps_ns, b[k].stamps_ns, err_msg=k)
        assert a[k].values.dtype == b[k].values.dtype == np.float64
        assert np.array_equal(a[k].values, b[k].values, equal_nan=True), k
        assert (a[k].labels is None) == (b[k].labels is None), k
        if a[k].labels is not None:
            assert list(a[k].labels) == list(b[k].labels), k  # type: ignore[arg-type]


# ------------------------------------------------------------------------------ values


@pytest.mark.parametrize("comp", ["none", "zstd", "lz4"])
def test_ros2_values_and_stamps(files: dict[str, Path], comp: str) -> None:
    out = read_messages([files[comp]], ROS2_REQUESTS)
    check_expected(out)
    assert out["f64"].topic == "/f64" and out["js2"].path == "/js.position[2]"


@pytest.mark.parametrize("comp", ["none", "zstd", "lz4"])
def test_fast_path_equals_library_path(files: dict[str, Path], comp: str) -> None:
    assert_same(
        read_messages([files[comp]], ROS2_REQUESTS),
        read_messages([files[comp]], ROS2_REQUESTS, fast=False),
    )


def test_layouts_are_read_by_offset_class_by_class(
    files: dict[str, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every message of a fixed layout, and of each class of a variable one (another frame_id
    or string length), is read by byte offset; the deserializer only cross-checks."""
    slow: dict[str, int] = {}
    original = TopicRead._library

    def spy(self: Any, block: Any, idx: Any, *args: Any) -> None:
        slow[self.topic.name] = slow.get(self.topic.name, 0) + len(idx)
        original(self, block, idx, *args)

    monkeypatch.setattr(TopicRead, "_library", spy)
    out = read_messages([files["zstd"]], ROS2_REQUESTS)
    check_expected(out)
    assert not slow, slow


@pytest.mark.parametrize("kind", ["unindexed", "unchunked", "unchunked_indexed", "big_endian"])
def test_unindexed_unchunked_big_endian(files: dict[str, Path], kind: str) -> None:
    reqs = [
        req("f64", "/f64.data"),
        req("vx", "/vec.vector.x", "header"),
        req("vz", "/vec.vector.z"),
    ]
    out = read_messages([files[kind]], reqs)
    np.testing.assert_array_equal(out["f64"].values, F64_DATA)
    np.testing.assert_array_equal(out["f64"].stamps_ns, LOG_NS)
    np.testing.assert_array_equal(out["vx"].stamps_ns, HDR_NS)
    np.testing.assert_array_equal(out["vx"].values, VEC[:, 0])
    np.testing.assert_array_equal(out["vz"].values, VEC[:, 2])
    assert_same(out, read_messages([files[kind]], reqs, fast=False))
    info = inspect_messages(files[kind])
    assert {t.name: t.count for t in info.topics} == {"/f64": N, "/vec": N}
    assert info.details["indexed"] is (kind in ("big_endian",))
    rate = info.topics[0].rate_hz
    assert rate is not None and 900 < rate < 1100


def test_split_log_is_concatenated_and_sorted(tmp_path: Path) -> None:
    parts = []
    for i, sl in enumerate((slice(0, N // 2), slice(N // 2, N))):
        w = BatchWriter()
        s = w.add_schema(
            "std_msgs/msg/Float64", "ros2msg", ros2_msgdef("std_msgs/msg/Float64").encode()
        )
        w.add_messages(w.add_channel("/f64", "cdr", s), LOG_NS[sl], float64_payloads(F64_DATA[sl]))
        w.write(tmp_path / f"part_{i}.mcap", chunk_size=1024)
        parts.append(tmp_path / f"part_{i}.mcap")
    reqs = [req("f", "/f64.data")]
    out = read_messages(parts[::-1], reqs)  # given in the wrong order
    np.testing.assert_array_equal(out["f"].stamps_ns, LOG_NS)
    np.testing.assert_array_equal(out["f"].values, F64_DATA)
    assert_same(out, read_messages(parts, reqs, fast=False))


def test_json_channels(files: dict[str, Path]) -> None:
    reqs = [
        req("v", "/js/sample.value"),
        req("v_stamp", "/js/sample.value", "stamp"),
        req("v_t", "/js/sample.value", "t"),
        req("arr", "/js/sample.nested.arr[1]"),
        req("flag", "/js/sample.nested.flag"),
        req("name", "/js/sample.name", kind="label"),
        req("free", "/js/free.v"),
    ]
    out = read_messages([files["json"]], reqs)
    np.testing.assert_array_equal(out["v"].values, F64_DATA)
    np.testing.assert_array_equal(out["v"].stamps_ns, LOG_NS)
    np.testing.assert_array_equal(out["v_stamp"].stamps_ns, HDR_NS)
    # float seconds → ns: within the float64 resolution of epoch seconds (~0.24 µs)
    assert np.max(np.abs(out["v_t"].stamps_ns - HDR_NS)) < 1_000
    np.testing.assert_array_equal(out["arr"].values, 2.0 * K)
    np.testing.assert_array_equal(out["flag"].values, (K % 2).astype(float))
    assert out["name"].labels is not None and list(out["name"].labels) == list(MODE_VAR)
    np.testing.assert_array_equal(out["free"].values, K.astype(float))
    assert_same(out, read_messages([files["json"]], reqs, fast=False))
    info = inspect_messages(files["json"])
    fields = {t.name: t.numeric_fields for t in info.topics}
    assert "/js/sample.nested.arr[2]" in fields["/js/sample"] and fields["/js/free"] == [
        "/js/free.v"
    ]


def test_ros2idl_schema(tmp_path: Path) -> None:
    idl = (
        "module test_msgs {\n  module msg {\n    struct Sample {\n"
        "      double value;\n      int32 count;\n      string name;\n    };\n  };\n};\n"
    )
    text = "=" * 80 + "\nIDL: test_msgs/msg/Sample\n" + idl
    path = tmp_path / "idl.mcap"
    with path.open("wb") as fh:
        w = Writer(fh, chunk_size=1024)
        w.start(profile="ros2", library="test")
        ch = w.register_channel(
            "/s", "cdr", w.register_schema("test_msgs/msg/Sample", "ros2idl", text.encode())
        )
        for k in range(N):  # CDR by hand: double (aligned 8), int32, string
            body = struct.pack("<dii", F64_DATA[k], k, 3) + b"ab\0"
            w.add_message(ch, int(LOG_NS[k]), b"\x00\x01\x00\x00" + body, int(LOG_NS[k]))
        w.finish()
    reqs = [req("v", "/s.value"), req("c", "/s.count"), req("n", "/s.name", kind="label")]
    out = read_messages([path], reqs)
    np.testing.assert_array_equal(out["v"].values, F64_DATA)
    np.testing.assert_array_equal(out["c"].values, K.astype(float))
    assert out["n"].labels is not None and set(out["n"].labels) == {"ab"}
    assert_same(out, read_messages([path], reqs, fast=False))
    info = inspect_messages(path)
    assert info.topics[0].numeric_fields == ["/s.value", "/s.count"]


def test_inspect_synthetic(files: dict[str, Path]) -> None:
    info = inspect_messages(files["zstd"])
    assert info.format == "mcap" and info.details["indexed"] is True
    assert info.details["compression"] == "zstd" and int(str(info.details["chunks"])) > 4
    topics = {t.name: t for t in info.topics}
    assert set(topics) == {"/f64", "/vec", "/js", "/js_var", "/mode", "/mode_var"}
    assert all(t.count == N for t in topics.values())
    assert topics["/vec"].type == "geometry_msgs/msg/Vector3Stamped"
    assert topics["/f64"].start_ns == LOG_NS[0] and topics["/f64"].end_ns == LOG_NS[-1]
    assert info.start_ns == LOG_NS[0] and info.end_ns == LOG_NS[-1]
    rate = topics["/f64"].rate_hz
    assert rate is not None and abs(rate - 1000) < 10
    assert "/vec.vector.x" in topics["/vec"].numeric_fields
    assert "/vec.header.stamp.sec" in topics["/vec"].numeric_fields
    assert "/js.position[0]" in topics["/js"].numeric_fields
    assert topics["/mode"].numeric_fields == [] and "/mode.data" in str(topics["/mode"].note)


# ------------------------------------------------------------------------------ errors


def raises(match: str, fn: Callable[[], object]) -> None:
    with pytest.raises(LogError, match=match):
        fn()


def test_request_errors(files: dict[str, Path]) -> None:
    p = [files["zstd"]]
    raises(
        r"no topic '/nope'; the topics are: .*/f64 \[std_msgs/msg/Float64\]",
        lambda: read_messages(p, [req("x", "/nope.data")]),
    )
    raises(
        r"/vec.vector.w: .*has no field 'w'.*numeric fields of /vec .*/vec.vector.x",
        lambda: read_messages(p, [req("x", "/vec.vector.w")]),
    )
    raises(
        r"has no field 'speed'.*/vec.header.stamp.sec",
        lambda: read_messages(p, [req("x", "/vec.speed")]),
    )
    raises(
        r"field 'data' of /mode is a string, not numeric",
        lambda: read_messages(p, [req("x", "/mode.data")]),
    )
    raises(
        r"/f64 \(std_msgs/msg/Float64\) has no std_msgs/Header",
        lambda: read_messages(p, [req("x", "/f64.data", "header")]),
    )
    raises(
        r"'position' is an array .*position\[0\]",
        lambda: read_messages(p, [req("x", "/js.position")]),
    )
    raises(
        r"'vector' of /vec is a geometry_msgs/msg/Vector3 message.*numeric fields: .*/vec.vector.x",
        lambda: read_messages(p, [req("x", "/vec.vector")]),
    )
    raises(
        r"no message of /js holds this field",
        lambda: read_messages(p, [req("x", "/js.position[5]")]),
    )
    raises(r"not a time", lambda: read_messages(p, [req("x", "/vec.vector.x", "header.frame_id")]))
    raises(
        r"string, not numeric",
        lambda: read_messages([files["json"]], [req("x", "/js/sample.name")]),
    )
    raises(
        r"no field 'nope' \(JSON\)",
        lambda: read_messages([files["json"]], [req("x", "/js/sample.nope")]),
    )
    raises(
        r"time field /js/sample.t_ns holds 1.7e\+18, not a number of seconds",
        lambda: read_messages([files["json"]], [req("x", "/js/sample.value", "t_ns")]),
    )


def test_file_errors(files: dict[str, Path], tmp_path: Path) -> None:
    lfs = tmp_path / "lfs.mcap"
    lfs.write_text("version https://git-lfs.github.com/spec/v1\noid sha256:abc\nsize 1234\n")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"hello world, not an mcap file at all")
    whole = files["zstd"].read_bytes()
    half = tmp_path / "half.mcap"
    half.write_bytes(whole[: len(whole) // 2])
    crlf = tmp_path / "crlf.mcap"
    crlf.write_bytes(whole.replace(b"\r\n", b"\n"))
    reqs = [req("x", "/f64.data")]
    for fn in (inspect_messages, lambda q: read_messages([q], reqs)):
        raises(r"lfs.mcap: is a Git LFS pointer", lambda fn=fn: fn(lfs))
        raises(r"empty.mcap: the file is empty", lambda fn=fn: fn(empty))
        raises(r"junk.mcap: not an MCAP file", lambda fn=fn: fn(junk))
        raises(r"half.mcap: truncated or incomplete MCAP", lambda fn=fn: fn(half))
        raises(r"crlf.mcap: .*line-ending conversion", lambda fn=fn: fn(crlf))
        raises(r"no such file", lambda fn=fn: fn(tmp_path / "missing.mcap"))
        (tmp_path / "folder").mkdir(exist_ok=True)  # a folder is opened as a ROS 2 bag
        raises(r"folder: not a ROS 2 bag", lambda fn=fn: fn(tmp_path / "folder"))


def test_corrupt_chunk(files: dict[str, Path], tmp_path: Path) -> None:
    from mcap.reader import make_reader

    data = bytearray(files["none"].read_bytes())
    with files["none"].open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    chunk = summary.chunk_indexes[1].chunk_start_offset
    records = chunk + 9 + 8 + 8 + 8 + 4 + 4 + 8  # uncompressed: the records follow
    data[records + 1 : records + 9] = (10**9).to_bytes(8, "little")  # first record's length
    bad = tmp_path / "corrupt.mcap"
    bad.write_bytes(bytes(data))
    reqs = [req("x", "/f64.data")]
    raises(
        r"corrupt.mcap: corrupt MCAP: chunk at byte \d+ fails its CRC check",
        lambda: read_messages([bad], reqs),
    )
    data[chunk + 9 + 24 : chunk + 9 + 28] = b"\0\0\0\0"  # no CRC: the record scan notices
    bad.write_bytes(bytes(data))
    raises(r"corrupt.mcap: corrupt MCAP: malformed record", lambda: read_messages([bad], reqs))
    # (mcap's own reader does not notice: it yields a short garbage message and drops the rest)


def test_no_messages_and_empty_topic(tmp_path: Path) -> None:
    none = tmp_path / "nothing.mcap"
    with none.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2")
        w.register_channel(
            "/a", "cdr", w.register_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data")
        )
        w.finish()
    raises(
        r"nothing.mcap: the log holds no messages \(topics: /a\)", lambda: inspect_messages(none)
    )
    raises(r"no messages", lambda: read_messages([none], [req("x", "/a.data")]))
    some = tmp_path / "some.mcap"
    with some.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2")
        s = w.register_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data")
        a, _ = w.register_channel("/a", "cdr", s), w.register_channel("/b", "cdr", s)
        w.add_message(a, 1, b"\x00\x01\x00\x00" + np.float64(1.5).tobytes(), 1)
        w.finish()
    assert read_messages([some], [req("x", "/a.data")])["x"].values.tolist() == [1.5]
    raises(
        r"topic /b \(std_msgs/msg/Float64\) has no messages",
        lambda: read_messages([some], [req("x", "/b.data")]),
    )
    counts = {t.name: t.count for t in inspect_messages(some).topics}
    assert counts == {"/a": 1, "/b": 0}


# ------------------------------------------------------------------------------ real files


REAL_MCAPS = sorted(str(p) for p in REAL.rglob("*.mcap")) if REAL.exists() else []


@need_real
@pytest.mark.parametrize("path", REAL_MCAPS, ids=lambda p: p.split("real_logs/")[-1])
def test_inspect_every_real_mcap(path: str) -> None:
    try:
        info = inspect_messages(Path(path))
    except LogError as err:
        assert "/bad_inputs/" in path, f"good file rejected: {err}"
        return
    assert isinstance(info, LogInfo) and info.format == "mcap"
    if "/mcap/" in path:
        assert info.topics and any(t.count > 0 for t in info.topics)


@need_real
def test_bad_inputs() -> None:
    raises(
        r"line-ending conversion",
        lambda: inspect_messages(BAD / "RISE-Maritime__keelson/2024-05-15.mcap"),
    )
    raises(
        r"Git LFS pointer",
        lambda: read_messages([BAD / "foxglove__mcap/demo.mcap"], [req("x", "/a.b")]),
    )
    arrow = BAD / "zhihongliuus__mcap_arrow/test.mcap"
    info = inspect_messages(arrow)
    assert info.topics[0].count == 1 and "schema encoding 'cdr'" in str(info.topics[0].note)
    raises(
        r"topic /example \(.*\) cannot be read: CDR messages with schema encoding 'cdr'",
        lambda: read_messages([arrow], [req("x", "/example.data")]),
    )
    rmw = BAD / "ros2__rosbag2/mcap_wrong_rmw_test/wrong_rmw_test_0.mcap"
    info = inspect_messages(rmw)
    assert {t.name: t.count for t in info.topics} == {"/test_topic": 3, "/array_topic": 4}
    assert all("wrong_format" in str(t.note) for t in info.topics)
    raises(
        r"message encoding 'wrong_format'.* not supported",
        lambda: read_messages([rmw], [req("x", "/test_topic.int32_value")]),
    )
    hohnik = REAL / "mcap/Hohnik__LaRobot/test.mcap"
    raises(
        r"topic pose \(.*\) cannot be read: message encoding 'protobuf'",
        lambda: read_messages([hohnik], [req("x", "pose.position.x")]),
    )
    out = read_messages([hohnik], [req("x", "mouse.clientX")])  # the JSON channel of the same file
    assert out["x"].values.size == 165


@need_real
def test_demo_steering_and_speed() -> None:
    info = inspect_messages(DEMO)
    topics = {t.name: t for t in info.topics}
    assert topics["/nissan/vehicle_steering"].numeric_fields == ["/nissan/vehicle_steering.data"]
    assert topics["/nissan/vehicle_speed"].numeric_fields == ["/nissan/vehicle_speed.data"]
    assert topics["/nissan/vehicle_steering"].count == 470
    rate = topics["/nissan/vehicle_speed"].rate_hz
    assert rate is not None and 29 < rate < 31
    reqs = [
        req("u", "/nissan/vehicle_steering.data"),
        req("y", "/nissan/vehicle_speed.data"),
        req("w", "/nissan/gps/duro/imu.angular_velocity.z", "header"),
        req("w_log", "/nissan/gps/duro/imu.angular_velocity.z"),
        req("status", "/nissan/gps/duro/status_string.data", kind="label"),
        req("cov", "/nissan/gps/duro/imu.orientation_covariance[8]"),
    ]
    out = read_messages([DEMO], reqs)
    assert_same(out, read_messages([DEMO], reqs, fast=False))
    assert out["u"].values.size == out["y"].values.size == 470
    assert -5.4 < out["u"].values.min() < -5.2 and 5.3 < out["y"].values.max() < 5.4
    offset_s = (out["w_log"].stamps_ns[0] - out["w"].stamps_ns[0]) * 1e-9
    assert 72_586_000 < offset_s < 72_587_500  # header.stamp 2023, log_time 2026 (README)
    raises(
        r"index \[9\] is out of range: .* has 9 elements",
        lambda: read_messages([DEMO], [req("x", "/nissan/gps/duro/imu.orientation_covariance[9]")]),
    )


@need_real
def test_cartpole_json_and_split_bag() -> None:
    reqs = [req("u", "/cartpole/action.value"), req("y", "/cartpole/state.pole_angle")]
    out = read_messages([CARTPOLE], reqs)
    assert_same(out, read_messages([CARTPOLE], reqs, fast=False))
    assert out["y"].values.size == 9989 and np.all(np.diff(out["y"].stamps_ns) >= 0)
    assert any("backwards" in n for n in out["y"].notes)
    parts = sorted(WBAG.glob("wbag_*.mcap"))
    reqs = [req("a", "AAA.data", kind="label"), req("h", "HHH.data", kind="label")]
    out = read_messages(parts, reqs)
    assert_same(out, read_messages(parts, reqs, fast=False))
    infos = [{t.name: t for t in inspect_messages(p).topics} for p in parts]
    assert out["a"].stamps_ns.size == sum(i["AAA"].count for i in infos)
    assert out["a"].stamps_ns[0] == infos[0]["AAA"].start_ns == 1001  # ns, not epoch (README)
    assert out["a"].stamps_ns[-1] == infos[-1]["AAA"].end_ns
    assert np.all(np.diff(out["a"].stamps_ns) >= 0)
    assert out["a"].labels is not None and out["a"].labels[0].startswith("Hello, world!")


@need_real
def test_inspect_speed_on_the_largest_real_mcap(capsys: pytest.CaptureFixture[str]) -> None:
    largest = max(REAL_MCAPS, key=lambda p: Path(p).stat().st_size if "bad_inputs" not in p else 0)
    t0 = time.perf_counter()
    info = inspect_messages(Path(largest))
    dt = time.perf_counter() - t0
    with capsys.disabled():
        print(
            f"\ninspect {Path(largest).name} ({Path(largest).stat().st_size} B): {dt * 1e3:.1f} ms"
        )
    assert info.topics  # speed is measured by bench/, not asserted here


# ------------------------------------------------------------------------------ writer


def test_write_mcap_round_trip(tmp_path: Path) -> None:
    n = 60_000
    t = np.arange(n) * 1e-3
    u, y = np.sin(3 * t), np.cos(2 * t) + 0.1
    sigma = np.where((t // 12) % 2 == 0, "1", "2")
    states = np.column_stack([t, -t, t**2])
    path = tmp_path / "sim.mcap"
    write_mcap(path, t, u, y, sigma, states)
    stamps = 1_700_000_000 * 10**9 + np.round(t * 1e9).astype(np.int64)
    reqs = [
        req("u", "/u.data"),
        req("y", "/y.data"),
        req("truth", "/truth/mode.data", kind="label"),
        *[req(f"x{i}", f"/truth/state.data[{i}]") for i in range(3)],
    ]
    out = read_messages([path], reqs)
    np.testing.assert_array_equal(out["u"].values, u)
    np.testing.assert_array_equal(out["y"].values, y)
    np.testing.assert_array_equal(out["u"].stamps_ns, stamps)
    assert out["truth"].labels is not None and list(out["truth"].labels) == list(sigma)
    for i in range(3):
        np.testing.assert_array_equal(out[f"x{i}"].values, states[:, i])
    # an independent decoder (mcap + mcap_ros2) sees the same messages
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    seen: dict[str, list[Any]] = {}
    with path.open("rb") as fh:
        reader = make_reader(fh, validate_crcs=True, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for _, ch, msg, dec in reader.iter_decoded_messages(log_time_order=False):
            seen.setdefault(ch.topic, []).append((msg.log_time, dec))
    assert {k: len(v) for k, v in seen.items()} == dict.fromkeys(
        ("/u", "/y", "/truth/mode", "/truth/state"), n
    )
    assert seen["/u"][123][1].data == u[123] and seen["/u"][123][0] == stamps[123]
    assert seen["/truth/mode"][-1][1].data == sigma[-1]
    assert list(seen["/truth/state"][7][1].data) == list(states[7])
    info = inspect_messages(path)
    assert info.details["compression"] == "zstd" and info.details["profile"] == "ros2"
    assert {t.name: t.count for t in info.topics}["/truth/state"] == n
