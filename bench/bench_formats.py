"""Benchmark the message-log readers: `slpv analyze` of a 1-hour 1 kHz log as MCAP and as ROS 2 /
ROS 1 bags against the same data as CSV, and `slpv inspect` of the MCAP. Not a test.

    python bench/bench_formats.py [--hours 1.0] [--formats mcap,ros2,ros1]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))

from bench_analyze import OUT, make_log, run_cli, timed  # noqa: E402

# a log as a robot writes it: two topics (u, y), 7.2 M messages per hour at 1 kHz
MSG_SIGNALS = """[signals]
time = "log"
u = "/u.data"
y = "/y.data"
"""
CSV_SIGNALS = """[signals]
time = "t"
u = "u"
y = "y"
"""


def write_message_logs(hours: float, formats: list[str]) -> dict[str, Path]:
    import polars as pl

    from slpv_cli.io.mcap_writer import write_mcap
    from slpv_cli.io.rosbag_writer import write_ros1_bag, write_ros2_bag

    csv, _ = make_log(hours)
    df = pl.read_csv(csv, schema_overrides={"sigma": pl.Utf8})
    t, u, y = (df[c].to_numpy() for c in ("t", "u", "y"))
    paths = {
        "mcap": OUT / f"paper_{hours:g}h_uy.mcap",
        "ros2": OUT / f"paper_{hours:g}h_uy_ros2",
        "ros1": OUT / f"paper_{hours:g}h_uy.bag",
    }
    writers = {
        "mcap": lambda p: write_mcap(p, t, u, y, None, None),
        "ros2": lambda p: write_ros2_bag(p, t, u, y, storage="mcap"),
        "ros1": lambda p: write_ros1_bag(p, t, u, y),
    }
    for key in formats:
        if not paths[key].exists():
            t0 = time.perf_counter()
            writers[key](paths[key])
            print(f"wrote {paths[key].name} in {time.perf_counter() - t0:.1f} s")
    return {k: paths[k] for k in formats}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--formats", default="mcap,ros2,ros1")
    args = ap.parse_args()
    formats = [f for f in args.formats.split(",") if f]
    csv, cfg = make_log(args.hours)
    logs = write_message_logs(args.hours, formats)
    text = cfg.read_text()
    start, end = text.index("[signals]"), text.index("[filter]")
    msg_cfg = OUT / "msg.toml"
    msg_cfg.write_text(text[:start] + MSG_SIGNALS + "\n" + text[end:])
    csv_cfg = OUT / "csv_uy.toml"
    csv_cfg.write_text(text[:start] + CSV_SIGNALS + "\n" + text[end:])
    wall_csv, peak_csv = run_cli(csv, csv_cfg)
    print(f"CSV : analyze {wall_csv:.2f} s, peak {peak_csv:.0f} MB")
    for key, path in logs.items():
        wall, peak = run_cli(path, msg_cfg)
        print(f"{key:<4}: analyze {wall:.2f} s ({wall / wall_csv:.2f}x CSV), peak {peak:.0f} MB")
    if "mcap" in logs:
        cmd = ["inspect", str(logs["mcap"]), "--json"]
        timed(cmd)
        wall, _ = timed(cmd)
        t0 = time.perf_counter()
        from slpv_cli.io.message_log import inspect_messages

        inspect_messages(logs["mcap"])
        took = time.perf_counter() - t0
        print(f"inspect MCAP: {wall:.2f} s as a command, {took:.3f} s in-process")


if __name__ == "__main__":
    main()
