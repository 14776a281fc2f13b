"""The ROS message layer (slpv_cli.io.ros) under every reader: the same field paths whatever way
a bag is opened, and the same policy in every format (README, "Reading message logs") for
dynamic arrays shorter than the index, undecodable messages, cross-check failures of the
byte-offset reader and stamps that go backwards. Each policy is tested on the same messages
written as an MCAP file (ROS 2 CDR), a ROS 1 bag, a ROS 2 sqlite3 bag and a ROS 2 mcap bag."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from slpv_cli.errors import LogError
from slpv_cli.io.message_log import inspect_messages, read_messages
from slpv_cli.io.messages import Series, SignalRequest, parse_signal_path
from slpv_cli.io.read_log import inspect_log
from slpv_cli.io.ros import columns

FOXY = get_typestore(Stores.ROS2_FOXY)
NOETIC = get_typestore(Stores.ROS1_NOETIC)
REAL = Path("/work/shared/real_logs")
CDR_TEST = REAL / "ros2_bag/ros2__rosbag2/mcap_cdr_test"

M = 200
T0 = 1_700_000_000 * 10**9
K = np.arange(M)
LOG_NS = T0 + K * 1_000_000
BACK = K % 50 == 25  # header stamps 10 ms back in time at these messages
HEAD_NS = T0 + (K - 10 * BACK) * 1_000_000 + 7
LEN = K % 4  # position has 0..3 elements
BAD = {5, 17, 140}  # undecodable /f messages
FORMATS = ["mcap", "ros1", "sqlite3", "ros2mcap"]


def req(name: str, path: str, time: str = "log") -> SignalRequest:
    return SignalRequest(name, parse_signal_path(path), time)


def _messages(store: Any, ros1: bool) -> dict[str, tuple[str, list[bytes]]]:
    ser = store.serialize_ros1 if ros1 else store.serialize_cdr
    stamp = store.types["builtin_interfaces/msg/Time"]
    hdr = store.types["std_msgs/msg/Header"]
    js = store.types["sensor_msgs/msg/JointState"]
    f64 = store.types["std_msgs/msg/Float64"]
    joints = []
    for k in range(M):
        h = (
            hdr(
                seq=k,
                stamp=stamp(sec=int(HEAD_NS[k] // 10**9), nanosec=int(HEAD_NS[k] % 10**9)),
                frame_id="",
            )
            if ros1
            else hdr(
                stamp=stamp(sec=int(HEAD_NS[k] // 10**9), nanosec=int(HEAD_NS[k] % 10**9)),
                frame_id="",
            )
        )
        n = int(LEN[k])
        msg = js(
            header=h,
            name=["j"] * n,
            position=np.arange(n, dtype=np.float64) + k,
            velocity=np.zeros(n),
            effort=np.zeros(0),
        )
        joints.append(ser(msg, "sensor_msgs/msg/JointState"))
    good = [ser(f64(data=float(k)), "std_msgs/msg/Float64") for k in range(M)]
    some_bad = [p[:3] if k in BAD else p for k, p in enumerate(good)]
    return {
        "/js": ("sensor_msgs/msg/JointState", joints),
        "/f": ("std_msgs/msg/Float64", some_bad),
        "/g": ("std_msgs/msg/Float64", [p[:3] for p in good]),
    }


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    folder = tmp_path_factory.mktemp("policy")
    out: dict[str, Path] = {}
    with Writer1(folder / "log.bag") as w1:
        for topic, (msgtype, payloads) in _messages(NOETIC, True).items():
            conn = w1.add_connection(topic, msgtype, typestore=NOETIC)
            for k, p in enumerate(payloads):
                w1.write(conn, int(LOG_NS[k]), p)
    out["ros1"] = folder / "log.bag"
    for plugin, key in ((StoragePlugin.SQLITE3, "sqlite3"), (StoragePlugin.MCAP, "ros2mcap")):
        with Writer2(folder / key, version=9, storage_plugin=plugin) as w2:
            conns = {
                t: w2.add_connection(t, msgtype, typestore=FOXY)
                for t, (msgtype, _) in _messages(FOXY, False).items()
            }
            msgs = _messages(FOXY, False)
            for k in range(M):  # interleaved, as a recorder writes them
                for t, (_, payloads) in msgs.items():
                    w2.write(conns[t], int(LOG_NS[k]), payloads[k])
        out[key] = folder / key
    out["mcap"] = next((folder / "ros2mcap").glob("*.mcap"))
    return out


def read(
    key: str, path: Path, requests: list[SignalRequest], fast: bool = True
) -> dict[str, Series]:
    return read_messages(path, requests, fast=fast)


# ------------------------------------------------------------------------------ field paths


@pytest.mark.skipif(not CDR_TEST.is_dir(), reason="no real logs")
def test_same_field_paths_whatever_way_the_real_bag_is_opened() -> None:
    ways: list[Callable[[], Any]] = [
        lambda: inspect_log(CDR_TEST),
        lambda: inspect_log(CDR_TEST / "metadata.yaml"),
        lambda: inspect_log(CDR_TEST / "cdr_test_0.mcap"),
        lambda: inspect_messages(CDR_TEST / "cdr_test_0.mcap"),
    ]
    got = [{t.name: t.numeric_fields for t in way().topics} for way in ways]
    assert len(got[0]["/array_topic"]) > 100
    assert all(g == got[0] for g in got[1:])


def test_same_field_paths_in_every_ros2_format(logs: dict[str, Path]) -> None:
    got = {
        key: {t.name: t.numeric_fields for t in inspect_log(logs[key]).topics}
        for key in ("mcap", "sqlite3", "ros2mcap")
    }
    assert got["mcap"] == got["sqlite3"] == got["ros2mcap"]
    assert "/js.position[0]" in got["mcap"]["/js"]
    ros1 = {t.name: t.numeric_fields for t in inspect_log(logs["ros1"]).topics}
    # ROS 1 names the time fields secs / nsecs; everything else is the same
    assert ros1["/js"][0] == "/js.header.seq"
    renamed = [p.replace(".secs", ".sec").replace(".nsecs", ".nanosec") for p in ros1["/js"][1:]]
    assert renamed == got["mcap"]["/js"] and ros1["/f"] == got["mcap"]["/f"]


# ------------------------------------------------------------------------------ policies


@pytest.mark.parametrize("key", FORMATS)
def test_short_dynamic_array_skips_the_message(logs: dict[str, Path], key: str) -> None:
    out = read(key, logs[key], [req("p2", "/js.position[2]"), req("p0", "/js.position[0]")])
    keep = LEN > 2
    np.testing.assert_array_equal(out["p2"].values, (K + 2)[keep])
    np.testing.assert_array_equal(out["p2"].stamps_ns, LOG_NS[keep])
    assert any(f"{M - keep.sum()} messages without /js.position[2]" in n for n in out["p2"].notes)
    np.testing.assert_array_equal(out["p0"].values, K[LEN > 0])
    with pytest.raises(LogError, match=r"no message of /js holds this field"):
        read(key, logs[key], [req("x", "/js.position[3]")])


@pytest.mark.parametrize("key", FORMATS)
def test_undecodable_messages_are_skipped(logs: dict[str, Path], key: str) -> None:
    for fast in (True, False):
        out = read(key, logs[key], [req("f", "/f.data")], fast=fast)
        keep = ~np.isin(K, sorted(BAD))
        np.testing.assert_array_equal(out["f"].values, K[keep].astype(float))
        np.testing.assert_array_equal(out["f"].stamps_ns, LOG_NS[keep])
        assert any("3 messages could not be decoded" in n for n in out["f"].notes)
    with pytest.raises(LogError, match=r"/g"):
        read(key, logs[key], [req("g", "/g.data")])


@pytest.mark.parametrize("key", FORMATS)
def test_cross_check_failure_lets_the_deserializer_decide(
    logs: dict[str, Path], key: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    original = columns.extract

    def wrong(*args: Any, **kw: Any) -> Any:
        ext = original(*args, **kw)
        ext.values[0] = ext.values[0] + 1.0  # a byte-offset reader gone wrong
        return ext

    monkeypatch.setattr(columns, "extract", wrong)
    out = read(key, logs[key], [req("p0", "/js.position[0]")])
    np.testing.assert_array_equal(out["p0"].values, K[LEN > 0])
    assert any("disagreed with the deserializer" in n for n in out["p0"].notes)


@pytest.mark.parametrize("key", FORMATS)
def test_backward_stamps_are_sorted_with_a_note(logs: dict[str, Path], key: str) -> None:
    out = read(key, logs[key], [req("p0", "/js.position[0]", "header")])
    has = LEN > 0
    order = np.argsort(HEAD_NS[has], kind="stable")
    np.testing.assert_array_equal(out["p0"].stamps_ns, HEAD_NS[has][order])
    np.testing.assert_array_equal(out["p0"].values, K[has][order])
    back = int(np.count_nonzero(np.diff(HEAD_NS[has]) < 0))
    assert back > 0
    assert any(f"goes backwards {back} times" in n for n in out["p0"].notes)
    assert (
        read(key, logs[key], [req("p0", "/js.position[0]", "header")], fast=False)[
            "p0"
        ].stamps_ns.tolist()
        == out["p0"].stamps_ns.tolist()
    )


def test_json_channels_follow_the_same_policy(tmp_path: Path) -> None:
    """MCAP JSON messages: a missing or null field skips the message, a message that is not
    JSON is skipped, stamps out of order are sorted, each with its note."""
    import json

    from mcap.writer import Writer

    path = tmp_path / "json.mcap"
    stamps = [T0 + k * 1_000_000 for k in range(M)]
    stamps[50], stamps[51] = stamps[51], stamps[50]
    with path.open("wb") as fh:
        w = Writer(fh)
        w.start()
        ch = w.register_channel("/j", "json", w.register_schema("s", "jsonschema", b"{}"))
        for k in range(M):
            msg: Any = {"v": float(k), "a": [k] * int(LEN[k])}
            if k == 7:
                msg["v"] = None
            if k == 8:
                del msg["v"]
            data = b"{not json" if k in BAD else json.dumps(msg).encode()
            w.add_message(ch, stamps[k], data, stamps[k])
        w.finish()
    out = read_messages([path], [req("v", "/j.v"), req("a2", "/j.a[2]")])
    keep = ~np.isin(K, [7, 8, *BAD])
    assert sorted(out["v"].values.tolist()) == K[keep].astype(float).tolist()
    assert np.all(np.diff(out["v"].stamps_ns) > 0)
    notes = out["v"].notes
    assert any("3 messages could not be decoded" in n for n in notes)
    assert any("2 messages without /j.v" in n for n in notes)
    assert any("goes backwards 1 times" in n for n in notes)
    np.testing.assert_array_equal(out["a2"].values, K[(LEN > 2) & ~np.isin(K, sorted(BAD))])
    # a field no message of the first block holds: taken for a typo, the fields listed
    with pytest.raises(LogError, match=r"/j has no field 'a\[3\]' \(JSON\); the numeric fields"):
        read_messages([path], [req("x", "/j.a[3]")])


def test_stamps_become_seconds_in_their_own_buffers() -> None:
    """messages_to_raw turns u's and y's ns stamps into seconds in place (one array of N
    less at the read's peak): the same bits as (stamps − t0) · 1e-9, whether u and y share one
    topic's stamps, are two views of one buffer (copied then) or apart; an array it may not
    write is copied, not changed."""
    from slpv_cli.io.read_log import SECONDS_BLOCK, _seconds_in_place, messages_to_raw

    rng = np.random.default_rng(5)
    n = 2 * SECONDS_BLOCK + 123  # blocks and a remainder
    stamps = 1_766_000_000 * 10**9 + np.cumsum(rng.integers(900_000, 1_100_000, n))
    t0 = int(stamps[0]) - 7_000
    want = (stamps - t0).astype(np.float64) * 1e-9
    own = stamps.copy()
    got = _seconds_in_place(own, t0)
    assert np.array_equal(got, want) and np.shares_memory(got, own)
    frozen = stamps.copy()
    frozen.flags.writeable = False
    kept = _seconds_in_place(frozen, t0)
    assert np.array_equal(kept, want) and np.array_equal(frozen, stamps)
    u_vals, y_vals = rng.normal(size=n), rng.normal(size=n)
    for shared in (True, False, "view"):
        s_y = stamps.copy()
        s_u = {True: s_y, False: stamps + 250_000, "view": s_y.view()}[shared]
        series = {
            "u": Series("/uy", "/uy.u", s_u, u_vals, None, []),
            "y": Series("/uy", "/uy.y", s_y, y_vals, None, []),
        }
        raw = messages_to_raw(Path("x.mcap"), "mcap", series)
        base = int(stamps[0])  # y's first stamp: u's are later (or the same)
        assert raw.epoch_start_ns == base
        assert np.array_equal(raw.t, (stamps - base).astype(np.float64) * 1e-9)
        u_ref = stamps + (250_000 if shared is False else 0)
        assert raw.u_t is not None
        assert np.array_equal(raw.u_t, (u_ref - base).astype(np.float64) * 1e-9)
        assert raw.u is u_vals and raw.y is y_vals
