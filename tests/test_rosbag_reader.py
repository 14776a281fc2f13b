"""ROS 1 / ROS 2 bags through the message-log reader (slpv_cli.io.message_log over ros1_bag and
ros2_bag) and the bag writer (rosbag_writer).

Small bags are written here from known arrays (with slpv's writers and with rosbags' own
writers and serializers) and read back; the real bags of /work/shared/real_logs are read in
place (sqlite files only through the reader's temporary copies), and the test module checks at
the end that nothing appeared or changed under /work/shared.
"""

from __future__ import annotations

import re
import shutil
import sqlite3
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from slpv_cli.errors import LogError
from slpv_cli.io import mcap_writer as mw
from slpv_cli.io import rosbag_writer as rw
from slpv_cli.io.message_log import inspect_messages, read_messages
from slpv_cli.io.messages import LogInfo, Series, SignalRequest, parse_signal_path
from slpv_cli.io.rosbag_writer import DEFAULT_T0_NS, write_ros1_bag, write_ros2_bag

SHARED = Path("/work/shared")
REAL = SHARED / "real_logs"
needs_real = pytest.mark.skipif(not REAL.is_dir(), reason="no /work/shared/real_logs")

N = 300
T = np.arange(N) * 0.01 + 0.0003 * np.sin(np.arange(N))  # 100 Hz with a little jitter
U = np.sin(T) * 3.0
Y = np.cos(2 * T) - 0.5
SIGMA = np.where(T < 1.5, "1", "mode two")
STATES = np.column_stack([U, Y, U * Y])
STAMPS = np.rint(T * 1e9).astype(np.int64) + DEFAULT_T0_NS

FOXY = get_typestore(Stores.ROS2_FOXY)
NOETIC = get_typestore(Stores.ROS1_NOETIC)


def req(name: str, path: str, time: str = "log", kind: str = "numeric") -> SignalRequest:
    return SignalRequest(name, parse_signal_path(path), time, kind)


def same_series(a: Series, b: Series) -> bool:
    if not np.array_equal(a.stamps_ns, b.stamps_ns):
        return False
    if a.labels is not None or b.labels is not None:
        return a.labels is not None and b.labels is not None and np.array_equal(a.labels, b.labels)
    return bool(np.array_equal(a.values, b.values, equal_nan=True))


def read_both(path: Path, requests: list[SignalRequest]) -> dict[str, Series]:
    """read_messages by byte offsets and by rosbags' deserializer: they must agree exactly."""
    fast = read_messages(path, requests)
    slow = read_messages(path, requests, fast=False)
    for name in fast:
        assert same_series(fast[name], slow[name]), f"fast and library paths differ for {name}"
    return fast


# ------------------------------------------------------------------------------- no side files


def _snapshot(root: Path) -> set[tuple[str, int, int]]:
    return {(str(p), p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*")}


@pytest.fixture(scope="module", autouse=True)
def shared_untouched() -> Iterator[None]:
    """Nothing under /work/shared may appear or change (e.g. sqlite -shm/-wal files)."""
    before = _snapshot(SHARED) if SHARED.is_dir() else set()
    yield
    if SHARED.is_dir():
        after = _snapshot(SHARED)
        assert after == before, f"/work/shared changed: {sorted(after ^ before)[:5]}"


# ------------------------------------------------------------------------------- writers


def test_writer_payloads_are_what_rosbags_serializes() -> None:
    f64 = FOXY.types["std_msgs/msg/Float64"]
    s = FOXY.types["std_msgs/msg/String"]
    ma = FOXY.types["std_msgs/msg/Float64MultiArray"]
    lay = FOXY.types["std_msgs/msg/MultiArrayLayout"]
    vals = np.array([1.5, -2.25, 1e300])
    for cdr, store, ser in ((True, FOXY, "serialize_cdr"), (False, NOETIC, "serialize_ros1")):
        f = getattr(store, ser)
        got = rw._split(mw.float64_payloads(vals, cdr))
        assert got == [bytes(f(f64(data=v), "std_msgs/msg/Float64")) for v in vals]
        texts = ["", "1", "mode two", "ünï", "1"]
        assert mw.string_payloads(texts, cdr) == [
            bytes(f(s(data=text), "std_msgs/msg/String")) for text in texts
        ]
        states = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
        want = [
            bytes(
                f(ma(layout=lay(dim=[], data_offset=0), data=row), "std_msgs/msg/Float64MultiArray")
            )
            for row in states
        ]
        assert rw._split(mw.float64_array_payloads(states, None, cdr)) == want


def test_writer_is_readable_by_anyreader(tmp_path: Path) -> None:

    n = 60_000
    t = np.arange(n) * 1e-3
    x = np.column_stack([np.sin(t), np.cos(t), t])
    sig = np.where(t < 30, "1", "2")
    for name, fn, kw in (
        ("b2", write_ros2_bag, {}),
        ("b2m", write_ros2_bag, {"storage": "mcap"}),
        ("b1.bag", write_ros1_bag, {}),
    ):
        fn(tmp_path / name, t, np.sin(t), np.cos(t), sig, x, **kw)
        with AnyReader([tmp_path / name]) as reader:
            counts = {k: v.msgcount for k, v in reader.topics.items()}
        assert counts == {"/u": n, "/y": n, "/truth/mode": n, "/truth/state": n}
    assert (tmp_path / "b2" / "metadata.yaml").is_file()


def test_writer_replaces_an_existing_bag_and_checks_inputs(tmp_path: Path) -> None:
    target = tmp_path / "bag"
    write_ros2_bag(target, T, U, Y)
    write_ros2_bag(target, T[:10], U[:10], Y[:10])  # replaced whole
    assert inspect_messages(target).topics[0].count == 10
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]  # no temporary left over
    with pytest.raises(ValueError, match="same length"):
        write_ros1_bag(tmp_path / "x.bag", T, U[:-1], Y)
    with pytest.raises(ValueError, match="storage"):
        write_ros2_bag(tmp_path / "y", T, U, Y, storage="rosbag")


# ------------------------------------------------------------------------------- written bags

PAPER_KINDS = [
    ("ros1", {}),
    ("ros1", {"compression": "bz2"}),
    ("ros1", {"compression": "lz4"}),
    ("ros2", {}),
    ("ros2", {"storage": "mcap"}),
    ("ros2", {"compression": "message"}),
    ("ros2", {"compression": "file"}),
]


@pytest.fixture(scope="module")
def paper_bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("paper_bags")
    out = {}
    for kind, kw in PAPER_KINDS:
        key = kind + "-" + "-".join(str(v) for v in kw.values())
        if kind == "ros1":
            path = folder / f"{key}.bag"
            write_ros1_bag(path, T, U, Y, SIGMA, STATES, **kw)
        else:
            path = folder / key
            write_ros2_bag(path, T, U, Y, SIGMA, STATES, **kw)
        out[key] = path
    return out


PAPER_REQUESTS = [
    req("u", "/u.data"),
    req("y", "/y.data"),
    req("truth", "/truth/mode.data", kind="label"),
    req("x0", "/truth/state.data[0]"),
    req("x2", "/truth/state.data[2]"),
]


@pytest.mark.parametrize(
    "key", [k + "-" + "-".join(str(v) for v in kw.values()) for k, kw in PAPER_KINDS]
)
def test_paper_bag_round_trip(paper_bags: dict[str, Path], key: str) -> None:
    out = read_both(paper_bags[key], PAPER_REQUESTS)
    for name in out:
        assert np.array_equal(out[name].stamps_ns, STAMPS)
    assert np.array_equal(out["u"].values, U)
    assert np.array_equal(out["y"].values, Y)
    assert np.array_equal(out["x0"].values, STATES[:, 0])
    assert np.array_equal(out["x2"].values, STATES[:, 2])
    assert out["truth"].labels is not None and out["truth"].values.size == 0
    assert list(out["truth"].labels) == list(SIGMA)
    assert out["u"].topic == "/u" and out["x2"].path == "/truth/state.data[2]"


@pytest.mark.parametrize("key", ["ros1-", "ros1-lz4", "ros2-", "ros2-mcap", "ros2-file"])
def test_inspect_written_bag(paper_bags: dict[str, Path], key: str) -> None:
    info = inspect_messages(paper_bags[key])
    assert isinstance(info, LogInfo)
    assert info.format == ("ros1bag" if key.startswith("ros1") else "ros2bag")
    assert info.start_ns == STAMPS[0] and info.end_ns == STAMPS[-1]
    topics = {t.name: t for t in info.topics}
    assert set(topics) == {"/u", "/y", "/truth/mode", "/truth/state"}
    for t in topics.values():
        assert t.count == N and t.rate_hz is not None and abs(t.rate_hz - 100) < 1
    assert topics["/u"].numeric_fields == ["/u.data"]
    assert topics["/truth/mode"].numeric_fields == []
    state = topics["/truth/state"]
    assert "/truth/state.data[0]" in state.numeric_fields
    assert "/truth/state.layout.dim[0].size" in state.numeric_fields
    assert state.note is not None and "dynamic" in state.note
    assert topics["/u"].type == "std_msgs/msg/Float64"
    if key == "ros1-lz4":
        assert info.details["compression"] == "lz4"
    if key == "ros2-file":
        assert info.details["compression"] == "zstd (file)"
        assert info.details["storage"] == "sqlite3"
    if key == "ros2-mcap":
        assert info.details["storage"] == "mcap"


def test_loose_storage_files(paper_bags: dict[str, Path], tmp_path: Path) -> None:
    """A single .db3 (message-compressed, no metadata) and a folder of storage files only."""
    src = paper_bags["ros2-message"]
    db = next(src.glob("*.db3"))
    single = tmp_path / "alone.db3"
    shutil.copyfile(db, single)
    out = read_messages(single, [req("u", "/u.data")])
    assert np.array_equal(out["u"].values, U)
    loose = tmp_path / "loose"
    loose.mkdir()
    shutil.copyfile(db, loose / "part_0.db3")
    info = inspect_messages(loose)
    assert any("no metadata.yaml" in n for n in info.notes)
    assert {t.name: t.count for t in info.topics}["/y"] == N
    assert not list(tmp_path.rglob("*-shm")) and not list(tmp_path.rglob("*-wal"))


def test_unapplied_wal_is_read_from_a_copy(paper_bags: dict[str, Path], tmp_path: Path) -> None:
    """A .db3 whose last messages are still in its -wal (a recorder that crashed)."""
    bag = tmp_path / "walbag"
    shutil.copytree(paper_bags["ros2-"], bag)
    db = next(bag.glob("*.db3"))
    conn = sqlite3.connect(db)
    conn.execute("PRAGMA journal_mode=WAL")
    conn.execute("PRAGMA wal_autocheckpoint=0")
    (tid,) = conn.execute("SELECT id FROM topics WHERE name='/u'").fetchone()
    payload = mw.float64_payloads(np.array([42.0]))[0].tobytes()
    conn.execute(
        "INSERT INTO messages (topic_id, timestamp, data) VALUES (?, ?, ?)",
        (tid, int(STAMPS[-1]) + 10**7, payload),
    )
    conn.commit()
    crashed = tmp_path / "crashed"
    crashed.mkdir()
    for p in bag.iterdir():  # copy while the WAL is still open and unapplied
        shutil.copyfile(p, crashed / p.name)
    conn.close()
    wal = crashed / (db.name + "-wal")
    assert wal.stat().st_size > 0
    before = _snapshot(crashed)
    out = read_messages(crashed, [req("u", "/u.data")])
    assert out["u"].values.size == N + 1 and out["u"].values[-1] == 42.0
    assert any("write-ahead log" in n for n in out["u"].notes)
    assert _snapshot(crashed) == before  # the user's files were not touched


# --- bags with headers and arrays, written with rosbags' own writers and serializers

M = 120
LOG_NS = DEFAULT_T0_NS + np.arange(M, dtype=np.int64) * 10_000_000
HEAD_NS = LOG_NS - 500_000_000 + (np.arange(M) % 7) * 1000  # header stamps 0.5 s earlier
VX = np.linspace(-1, 1, M)
POS_LEN = np.where(np.arange(M) % 10 == 3, 1, 3)  # every 10th message has a single joint
NAMES = [f"j{k % 4}" * (1 + k % 3) for k in range(M)]  # names of varying length


def _custom_messages(store: Any, ros1: bool) -> list[tuple[str, str, list[tuple[int, object]]]]:
    time_t = store.types["builtin_interfaces/msg/Time"]
    header_t = store.types["std_msgs/msg/Header"]
    vec_t = store.types["geometry_msgs/msg/Vector3"]

    def header(k: int, frame: str) -> object:
        stamp = time_t(sec=int(HEAD_NS[k] // 10**9), nanosec=int(HEAD_NS[k] % 10**9))
        if ros1:
            return header_t(seq=k, stamp=stamp, frame_id=frame)
        return header_t(stamp=stamp, frame_id=frame)

    v3s = store.types["geometry_msgs/msg/Vector3Stamped"]
    tws = store.types["geometry_msgs/msg/TwistStamped"]
    twist = store.types["geometry_msgs/msg/Twist"]
    js = store.types["sensor_msgs/msg/JointState"]
    f64 = store.types["std_msgs/msg/Float64"]
    vec = [
        (
            int(LOG_NS[k]),
            v3s(header=header(k, "base" * (1 + k % 2)), vector=vec_t(x=VX[k], y=k, z=-k)),
        )
        for k in range(M)
    ]
    tw = [
        (
            int(LOG_NS[k]),
            tws(
                header=header(k, "odom"),
                twist=twist(
                    linear=vec_t(x=VX[k], y=0.0, z=0.0), angular=vec_t(x=0.0, y=0.0, z=2 * VX[k])
                ),
            ),
        )
        for k in range(M)
    ]
    joints = []
    for k in range(M):
        n = int(POS_LEN[k])
        joints.append(
            (
                int(LOG_NS[k]),
                js(
                    header=header(k, ""),
                    name=[NAMES[k]] * n,
                    position=np.arange(n, dtype=np.float64) + k,
                    velocity=np.zeros(n),
                    effort=np.array([], dtype=np.float64),
                ),
            )
        )
    secs = [(int(LOG_NS[k]), f64(data=float(HEAD_NS[k]) * 1e-9)) for k in range(M)]
    return [
        ("/vec", "geometry_msgs/msg/Vector3Stamped", vec),
        ("/twist", "geometry_msgs/msg/TwistStamped", tw),
        ("/joints", "sensor_msgs/msg/JointState", joints),
        ("/secs", "std_msgs/msg/Float64", secs),
    ]


@pytest.fixture(scope="module")
def custom_bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    folder = tmp_path_factory.mktemp("custom")
    out = {}
    path = folder / "custom.bag"
    with Writer1(path) as w1:
        w1.add_connection("/empty", "std_msgs/msg/Float64", typestore=NOETIC)
        for topic, msgtype, msgs in _custom_messages(NOETIC, True):
            conn = w1.add_connection(topic, msgtype, typestore=NOETIC)
            for t, msg in msgs:
                w1.write(conn, t, NOETIC.serialize_ros1(msg, msgtype))
    out["ros1"] = path
    for plugin, key in ((StoragePlugin.SQLITE3, "sqlite3"), (StoragePlugin.MCAP, "mcap")):
        path = folder / key
        with Writer2(path, version=9, storage_plugin=plugin) as w2:
            w2.add_connection("/empty", "std_msgs/msg/Float64", typestore=FOXY)
            for topic, msgtype, msgs in _custom_messages(FOXY, False):
                conn = w2.add_connection(topic, msgtype, typestore=FOXY)
                for t, msg in msgs:
                    w2.write(conn, t, FOXY.serialize_cdr(msg, msgtype))
        out[key] = path
    return out


@pytest.mark.parametrize("key", ["ros1", "sqlite3", "mcap"])
def test_header_time_fields_and_arrays(custom_bags: dict[str, Path], key: str) -> None:
    path = custom_bags[key]
    requests = [
        req("vx", "/vec.vector.x", "header"),
        req("vy_log", "/vec.vector.y"),
        req("wz", "/twist.twist.angular.z", "header.stamp"),
        req("p0", "/joints.position[0]", "header"),
        req("p2", "/joints.position[2]"),
        req("name", "/joints.name[0]", kind="label"),
        req("secs", "/secs.data", "data"),
    ]
    out = read_both(path, requests)
    assert np.array_equal(out["vx"].values, VX) and np.array_equal(out["vx"].stamps_ns, HEAD_NS)
    assert np.array_equal(out["vy_log"].values, np.arange(M)) and np.array_equal(
        out["vy_log"].stamps_ns, LOG_NS
    )
    assert any("-0.500 s" in n for n in out["vx"].notes)  # header vs log offset reported
    assert np.array_equal(out["wz"].values, 2 * VX) and np.array_equal(out["wz"].stamps_ns, HEAD_NS)
    assert np.array_equal(out["p0"].values, np.arange(M)) and np.array_equal(
        out["p0"].stamps_ns, HEAD_NS
    )
    has3 = POS_LEN == 3
    assert np.array_equal(out["p2"].values, (np.arange(M) + 2)[has3])
    assert np.array_equal(out["p2"].stamps_ns, LOG_NS[has3])
    assert any("array too short" in n for n in out["p2"].notes)
    assert out["name"].labels is not None and list(out["name"].labels) == NAMES
    assert np.array_equal(out["secs"].stamps_ns, np.rint(HEAD_NS * 1e-9 * 1e9).astype(np.int64))
    if key == "ros1":  # ROS 1 spelling of the time fields
        alt = read_messages(
            path, [req("s", "/vec.header.stamp.secs"), req("n", "/vec.header.stamp.nsecs")]
        )
        assert np.array_equal(alt["s"].values, HEAD_NS // 10**9)
        assert np.array_equal(alt["n"].values, HEAD_NS % 10**9)


def test_big_endian_cdr(tmp_path: Path) -> None:
    from rosbags.rosbag2 import Writer as Writer2

    path = tmp_path / "be"
    msgs = _custom_messages(FOXY, False)
    with Writer2(path, version=9) as w2:
        for topic, msgtype, items in msgs[:3]:
            conn = w2.add_connection(topic, msgtype, typestore=FOXY)
            for t, msg in items:
                w2.write(conn, t, FOXY.serialize_cdr(msg, msgtype, little_endian=False))
    out = read_both(path, [req("vx", "/vec.vector.x", "header"), req("p0", "/joints.position[0]")])
    assert np.array_equal(out["vx"].values, VX) and np.array_equal(out["vx"].stamps_ns, HEAD_NS)
    assert np.array_equal(out["p0"].values, np.arange(M))


@pytest.mark.parametrize("key", ["ros1", "sqlite3"])
def test_inspect_header_and_array_fields(custom_bags: dict[str, Path], key: str) -> None:
    info = inspect_messages(custom_bags[key])
    topics = {t.name: t for t in info.topics}
    assert topics["/empty"].count == 0 and topics["/empty"].start_ns is None
    assert topics["/joints"].count == M
    joints = topics["/joints"].numeric_fields
    assert "/joints.position[0]" in joints and "/joints.effort[0]" in joints
    assert not any("name" in f for f in joints)
    stamp = "/vec.header.stamp.secs" if key == "ros1" else "/vec.header.stamp.sec"
    assert stamp in topics["/vec"].numeric_fields
    assert "/vec.vector.z" in topics["/vec"].numeric_fields
    note = topics["/joints"].note or ""
    assert "dynamic" in note and "position" in note


@pytest.mark.parametrize("key", ["ros1", "sqlite3", "mcap"])
def test_request_errors(
    custom_bags: dict[str, Path], paper_bags: dict[str, Path], key: str
) -> None:
    path = custom_bags[key]
    with pytest.raises(LogError, match=r"no topic '/nope'; the topics are: .*/joints"):
        read_messages(path, [req("a", "/nope.data")])
    with pytest.raises(LogError, match=r"has no field 'foo'.*numeric fields .*/vec\.vector\.x"):
        read_messages(path, [req("a", "/vec.vector.foo")])
    with pytest.raises(LogError, match=r"field 'header.frame_id' of /vec is a string, not numeric"):
        read_messages(path, [req("a", "/vec.header.frame_id")])
    with pytest.raises(LogError, match=r"'vector' of /vec is a geometry_msgs/msg/Vector3 message"):
        read_messages(path, [req("a", "/vec.vector.x"), req("b", "/vec.vector")])
    with pytest.raises(LogError, match=r"'position' is an array .*position\[0\]"):
        read_messages(path, [req("a", "/joints.position")])
    with pytest.raises(LogError, match=r"/secs \(std_msgs/msg/Float64\) has no std_msgs/Header"):
        read_messages(path, [req("a", "/secs.data", "header")])
    with pytest.raises(LogError, match=r"/empty \(std_msgs/msg/Float64\) has no messages"):
        read_messages(path, [req("a", "/empty.data")])
    with pytest.raises(LogError, match=r"no message of /joints holds this field"):
        read_messages(path, [req("a", "/joints.position[7]")])
    with pytest.raises(LogError, match=re.escape(str(path))):
        read_messages(path, [req("a", "/vec.vector.x", "vector")])  # a struct that is no time
    with pytest.raises(LogError, match=r"time source 'header\.\.stamp' is not"):
        read_messages(path, [req("a", "/vec.vector.x", "header..stamp")])
    with pytest.raises(LogError, match=r"/truth/mode.data.*is a string, not numeric"):
        read_messages(paper_bags["ros2-"], [req("a", "/truth/mode.data")])


# ------------------------------------------------------------------------------- bad inputs


@needs_real
@pytest.mark.parametrize(
    ("rel", "match", "listed"),
    [
        ("bad_inputs/cruise-automation__rosbag.js/empty-file.bag", "empty", False),
        ("bad_inputs/cruise-automation__rosbag.js/no-messages.bag", "no messages", False),
        (
            "bad_inputs/cruise-automation__webviz/bag-with-empty-message-definition.bag",
            "empty",
            True,
        ),
        ("bad_inputs/ros2__rosbag2/mcap_wrong_rmw_test", "wrong_format", True),
        ("bad_inputs/foxglove__mcap/demo.mcap", "Git LFS pointer", False),
        ("ros2_bag/ros2__rosbag2/sqlite3_empty_bag", "no messages", False),
    ],
)
def test_real_bad_inputs(rel: str, match: str, listed: bool) -> None:
    """A log none of whose topics can be decoded is listed by inspect, with a note saying why
    (as for MCAP); reading it is one clear error naming the path."""
    path = REAL / rel
    if listed:
        notes = [
            n for n in inspect_messages(path).notes if "no topic of the log can be decoded" in n
        ]
        assert len(notes) == 1 and re.search(match, notes[0]), notes
    else:
        with pytest.raises(LogError, match=match) as info:
            inspect_messages(path)
        assert str(path) in str(info.value)
    with pytest.raises(LogError, match=re.escape(str(path))):
        read_messages(path, [req("a", "/topic.data")])


@needs_real
def test_webviz_empty_definition_read() -> None:
    path = REAL / "bad_inputs/cruise-automation__webviz/bag-with-empty-message-definition.bag"
    with pytest.raises(LogError, match=r"/led_array_status.*message definition is empty"):
        read_messages(path, [req("a", "/led_array_status.data")])


def test_made_up_bad_inputs(tmp_path: Path, paper_bags: dict[str, Path]) -> None:
    good = paper_bags["ros1-"]
    cut = tmp_path / "cut.bag"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(LogError, match=r"cut\.bag: truncated ROS 1 bag"):
        inspect_messages(cut)
    raw = bytearray(good.read_bytes())
    at = raw.index(b"index_pos=") + len(b"index_pos=")
    raw[at : at + 8] = bytes(8)
    unindexed = tmp_path / "unindexed.bag"
    unindexed.write_bytes(bytes(raw))
    with pytest.raises(LogError, match=r"unindexed\.bag: the bag has no index.*reindex"):
        inspect_messages(unindexed)
    lfs = tmp_path / "pointer.bag"
    lfs.write_text("version https://git-lfs.github.com/spec/v1\noid sha256:abc\nsize 12345\n")
    with pytest.raises(LogError, match=r"pointer\.bag: is a Git LFS pointer"):
        inspect_messages(lfs)
    nothing = tmp_path / "nothing"
    nothing.mkdir()
    (nothing / "readme.txt").write_text("hello")
    with pytest.raises(LogError, match=r"nothing: not a ROS 2 bag: no metadata.yaml"):
        inspect_messages(nothing)
    with pytest.raises(LogError, match="no such file"):
        inspect_messages(tmp_path / "missing.bag")
    text = tmp_path / "notes.bag"
    text.write_text("just some text\n")
    with pytest.raises(LogError, match=r"notes\.bag: not a ROS 1 bag"):
        inspect_messages(text)
    broken = tmp_path / "broken"
    shutil.copytree(paper_bags["ros2-"], broken)
    for db in broken.glob("*.db3"):
        db.unlink()
    with pytest.raises(LogError, match=r"storage files of metadata\.yaml are missing"):
        inspect_messages(broken)
    for key, pattern in (("ros2-", "*.db3"), ("ros2-mcap", "*.mcap")):
        half = tmp_path / f"half-{key}"
        shutil.copytree(paper_bags[key], half)
        for f in half.glob(pattern):
            f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
        with pytest.raises(LogError, match=re.escape(str(half))):
            inspect_messages(half)
        with pytest.raises(LogError, match=re.escape(str(half))):
            read_messages(half, [req("u", "/u.data")])
    garbage = tmp_path / "garbage"
    shutil.copytree(paper_bags["ros2-"], garbage)
    for db in garbage.glob("*.db3"):
        db.write_bytes(b"SQLite format 3\x00" + b"\x00" * 200)
    with pytest.raises(LogError, match="garbage"):
        read_messages(garbage, [req("u", "/u.data")])


# ------------------------------------------------------------------------------- real bags


def _real_bags() -> list[Path]:
    if not REAL.is_dir():
        return []
    return sorted(
        [*REAL.glob("ros1_bag/*/*.bag"), *REAL.glob("ros2_bag/*/*"), *REAL.glob("bad_inputs/*/*")]
    )


@needs_real
@pytest.mark.parametrize("path", _real_bags(), ids=lambda p: str(p.relative_to(REAL)))
def test_every_real_bag_inspects_or_fails_cleanly(path: Path) -> None:
    try:
        info = inspect_messages(path)
    except LogError as err:
        assert str(path) in str(err)
        assert "bad_inputs" in str(path) or path.name == "sqlite3_empty_bag"
        return
    if "bad_inputs" in str(path):  # listed, with why none of it can be read
        assert any(n.startswith("no topic of the log can be decoded") for n in info.notes)
        return
    assert sum(t.count for t in info.topics) > 0
    assert info.start_ns is not None and info.end_ns is not None and info.start_ns <= info.end_ns
    assert any(t.numeric_fields or t.type.endswith(("String", "Strings")) for t in info.topics)


@needs_real
@pytest.mark.parametrize("name", ["sqlite3_talker", "mcap_talker"])
def test_qos_trap_folders_report_their_messages(name: str) -> None:
    path = REAL / "ros2_bag/ros2__rosbag2" / name
    with AnyReader([path]) as reader:  # the trap: the folder reader yields nothing
        assert sum(1 for _ in reader.messages()) == 0
    info = inspect_messages(path)
    counts = {t.name: t.count for t in info.topics}
    assert counts["/topic"] == 10 and counts["/rosout"] == 10
    assert any("QoS" in n for n in info.notes)
    out = read_both(path, [req("level", "/rosout.level"), req("text", "/topic.data", kind="label")])
    assert out["level"].values.size == 10 and set(out["level"].values) == {20.0}
    assert out["text"].labels is not None and out["text"].labels[0] == "Hello, world! 0"
    if name == "sqlite3_talker":  # rcl_interfaces/msg/Log is a stub in the bag
        assert any("default ROS2_FOXY definition" in n for n in out["level"].notes)


@needs_real
def test_real_turtlesim_counts_and_anyreader_values() -> None:
    path = REAL / "ros1_bag/cruise-automation__rosbag.js/example.bag"
    out = read_both(
        path, [req("u", "/turtle1/cmd_vel.linear.x"), req("y", "/turtle1/pose.linear_velocity")]
    )
    assert out["u"].values.size == 357 and out["y"].values.size == 1344
    ref_t, ref_v = [], []
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic == "/turtle1/pose"]
        for conn, t, raw in reader.messages(connections=conns):
            ref_t.append(t)
            ref_v.append(reader.deserialize(raw, conn.msgtype).linear_velocity)
    assert np.array_equal(out["y"].stamps_ns, np.array(ref_t)) and np.array_equal(
        out["y"].values, ref_v
    )
    for variant in ("example-bz2.bag", "example-lz4.bag"):
        other = read_messages(path.with_name(variant), [req("y", "/turtle1/pose.linear_velocity")])
        assert same_series(other["y"], out["y"])
    with pytest.raises(
        LogError, match=r"/turtle1/cmd_vel \(geometry_msgs/msg/Twist\) has no std_msgs/Header"
    ):
        read_messages(path, [req("u", "/turtle1/cmd_vel.linear.x", "header")])
    info = inspect_messages(path)
    assert {t.name: t.count for t in info.topics}["/tf"] == 2688  # two connections, merged


@needs_real
def test_real_joint_states_and_unsorted_chunks() -> None:
    path = REAL / "ros1_bag/facontidavide__PlotJuggler/fake_joint_state.bag"
    out = read_both(
        path,
        [
            req("u", "/fake_joints_state.position[0]"),
            req("y", "/fake_joints_state.position[1]", "header"),
        ],
    )
    assert out["u"].values.size == 2725 and out["y"].values.size == 2725
    assert abs(out["u"].values[0] - 1.0875) < 1e-4
    unsorted = REAL / "ros1_bag/cruise-automation__rosbag.js/example-unsorted-chunks.bag"
    lab = read_messages(unsorted, [req("l", "foo.data", kind="label")])["l"]
    assert np.all(np.diff(lab.stamps_ns) > 0) and lab.stamps_ns[0] == 10**9
    assert any("epoch" in n for n in lab.notes)


@needs_real
def test_real_ros2_without_definitions_and_with_compression() -> None:
    path = REAL / "ros2_bag/facontidavide__PlotJuggler/rosbag2_test"
    out = read_both(
        path, [req("y", "/pose.pose.position.x", "header"), req("u", "/battery.voltage")]
    )
    assert out["y"].values.size == 1565 and out["u"].values.size == 1565
    assert any("default ROS2_FOXY" in n for n in out["y"].notes)
    with pytest.raises(LogError, match=r"/rosout \(rcl_interfaces/msg/Log\) has no messages"):
        read_messages(path, [req("a", "/rosout.level")])
    for name, counts in (
        ("sqlite3_zstd_file_compression", {"/topic": 383, "/rosout": 392}),
        ("sqlite3_zstd_message_compression", {"/topic": 369, "/rosout": 758}),
    ):
        folder = REAL / "ros2_bag/ros2__rosbag2" / name
        info = inspect_messages(folder)
        got = {t.name: t.count for t in info.topics}
        assert {k: got[k] for k in counts} == counts
        res = read_both(
            folder, [req("lvl", "/rosout.level"), req("txt", "/topic.data", kind="label")]
        )
        assert res["lvl"].values.size == counts["/rosout"]
        assert res["txt"].labels is not None and res["txt"].labels[0].startswith("Hello, world!")


@needs_real
def test_real_split_mcap_and_service_events() -> None:
    info = inspect_messages(REAL / "ros2_bag/ros2__rosbag2/mcap_wbag_split5")
    assert sum(t.count for t in info.topics) == 6074 and info.details["files"] == 5
    assert any("metadata.yaml's time span" in n for n in info.notes)
    events = REAL / "ros2_bag/ros2__rosbag2/mcap_bag_with_topics_and_service_events"
    info = inspect_messages(events)
    notes = {t.name: t.note or "" for t in info.topics}
    assert "cannot be decoded" in notes["/test_service1/_service_event"]
    out = read_messages(events, [req("s", "/test_topic1.string_value", kind="label")])
    assert out["s"].labels is not None and out["s"].labels.size == 1
    with pytest.raises(LogError, match=r"/test_service1/_service_event .*cannot be decoded"):
        read_messages(events, [req("s", "/test_service1/_service_event.info.event_type")])
    cdr = read_both(
        REAL / "ros2_bag/ros2__rosbag2/sqlite3_cdr_test",
        [req("a", "/array_topic.float64_values[0]"), req("b", "/test_topic.uint64_value"),
         req("c", "/array_topic.alignment_check"), req("d", "/test_topic.bool_value")],
    )  # fmt: skip
    mc = read_messages(
        REAL / "ros2_bag/ros2__rosbag2/mcap_cdr_test",
        [req("a", "/array_topic.float64_values[0]"), req("b", "/test_topic.uint64_value"),
         req("c", "/array_topic.alignment_check"), req("d", "/test_topic.bool_value")],
    )  # fmt: skip
    for k in cdr:
        assert same_series(cdr[k], mc[k])
