"""Benchmark the message-log readers alone: read /u.data and /y.data of a 1-hour 1 kHz log
(7.2 M messages) in every format, in-process (best of `--repeat`, after one warm-up), and the
same read through the library (rosbags for ROS 1 and ROS 2 sqlite3, mcap + rosbags for MCAP)
for the formats where slpv keeps a hand-written container path. Not a test.

    python bench/bench_readers.py [--hours 1.0] [--formats mcap,ros2mcap,ros2db3,ros1]
                                  [--repeat 3] [--library] [--container] [--out DIR]

Timings on a shared machine vary: compare figures of one run, or the best of several.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))

TOPICS = ("/u", "/y")


def write_logs(out: Path, hours: float, formats: list[str]) -> dict[str, Path]:
    """The simulated log (bench_analyze.make_log's system) in every requested format."""
    import bench_analyze
    import polars as pl

    from slpv_cli.io.mcap_writer import write_mcap
    from slpv_cli.io.rosbag_writer import write_ros1_bag, write_ros2_bag

    bench_analyze.OUT = out
    csv, _ = bench_analyze.make_log(hours)
    df = pl.read_csv(csv, schema_overrides={"sigma": pl.Utf8})
    t, u, y = (df[c].to_numpy() for c in ("t", "u", "y"))
    tag = f"paper_{hours:g}h_uy"
    paths = {
        "mcap": out / f"{tag}.mcap",
        "ros2mcap": out / f"{tag}_ros2",
        "ros2db3": out / f"{tag}_ros2db3",
        "ros1": out / f"{tag}.bag",
    }
    writers: dict[str, Callable[[Path], None]] = {
        "mcap": lambda p: write_mcap(p, t, u, y, None, None),
        "ros2mcap": lambda p: write_ros2_bag(p, t, u, y, storage="mcap"),
        "ros2db3": lambda p: write_ros2_bag(p, t, u, y, storage="sqlite3"),
        "ros1": lambda p: write_ros1_bag(p, t, u, y),
    }
    for key in formats:
        if not paths[key].exists():
            t0 = time.perf_counter()
            writers[key](paths[key])
            print(f"wrote {paths[key].name} in {time.perf_counter() - t0:.1f} s", flush=True)
    return {k: paths[k] for k in formats}


def slpv_read(key: str, path: Path) -> dict[str, np.ndarray]:
    from slpv_cli.io.messages import SignalRequest, parse_signal_path

    reqs = [SignalRequest(t[1:], parse_signal_path(f"{t}.data")) for t in TOPICS]
    from slpv_cli.io.message_log import read_messages

    got = read_messages(path, reqs)
    return {k: s.values for k, s in got.items()}


def library_read(key: str, path: Path) -> dict[str, np.ndarray]:
    """The same values through the libraries only: every message deserialized by rosbags."""
    vals: dict[str, list[float]] = {t[1:]: [] for t in TOPICS}
    if key == "mcap":
        from mcap.reader import make_reader
        from rosbags.typesys import Stores, get_typestore

        store = get_typestore(Stores.ROS2_HUMBLE)
        with path.open("rb") as fh:
            for _, ch, msg in make_reader(fh).iter_messages(topics=list(TOPICS)):
                m = store.deserialize_cdr(msg.data, "std_msgs/msg/Float64")
                vals[ch.topic[1:]].append(m.data)
    else:
        from rosbags.highlevel import AnyReader

        with AnyReader([path]) as reader:
            conns = [c for c in reader.connections if c.topic in TOPICS]
            for conn, _, raw in reader.messages(connections=conns):
                vals[conn.topic[1:]].append(reader.deserialize(raw, conn.msgtype).data)
    return {k: np.asarray(v) for k, v in vals.items()}


def library_container(key: str, path: Path) -> dict[str, np.ndarray]:
    """The container alone through rosbags (raw payloads, nothing decoded): what a
    hand-written container path (ROS 1 index, sqlite3 aggregation) is measured against."""
    from rosbags.highlevel import AnyReader

    sizes: dict[str, list[int]] = {t[1:]: [] for t in TOPICS}
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic in TOPICS]
        for conn, _, raw in reader.messages(connections=conns):
            sizes[conn.topic[1:]].append(len(raw))
    return {k: np.asarray(v) for k, v in sizes.items()}


def best(fn: Callable[[], dict[str, np.ndarray]], repeat: int) -> tuple[float, int]:
    """Best wall time of `repeat` runs after a warm-up (numba cache, page cache); with
    repeat = 0 the one run is the figure."""
    times = []
    for _ in range(repeat + 1):
        t0 = time.perf_counter()
        got = fn()
        times.append(time.perf_counter() - t0)
    return min(times[1:] or times), sum(v.size for v in got.values())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--formats", default="mcap,ros2mcap,ros2db3,ros1")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--library", action="store_true", help="also time the library-only read")
    ap.add_argument(
        "--container", action="store_true", help="also time rosbags' container alone (bags)"
    )
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "out")
    args = ap.parse_args()
    formats = [f for f in args.formats.split(",") if f]
    args.out.mkdir(parents=True, exist_ok=True)
    logs = write_logs(args.out, args.hours, formats)
    for key, path in logs.items():
        wall, n = best(lambda key=key, path=path: slpv_read(key, path), args.repeat)
        print(f"{key:<9} slpv    {wall:7.2f} s  ({n / wall / 1e6:5.2f} M msg/s)", flush=True)
        if args.library:
            wall, n = best(lambda key=key, path=path: library_read(key, path), 0)
            print(f"{key:<9} library {wall:7.2f} s  ({n / wall / 1e6:5.2f} M msg/s)", flush=True)
        if args.container and key != "mcap":
            wall, n = best(lambda key=key, path=path: library_container(key, path), 0)
            print(f"{key:<9} rosbags container only {wall:7.2f} s", flush=True)


if __name__ == "__main__":
    main()
