"""Which numeric signals of a log are likely u and y: a score from their names (pure, on LogInfo).

Names that say "command" (cmd, control, action, setpoint, steer, input, …) make an input;
names that say "measurement" (pose, state, speed, velocity, angle, output, …) an output. A CSV
column or topic named exactly `u` / `y` wins. Time stamps, covariances, array layouts, the
truth columns slpv itself writes and bookkeeping topics are never candidates.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from slpv_cli.io.messages import LogInfo

_U_WORDS = {
    "cmd": 3, "command": 3, "control": 3, "ctrl": 3, "action": 3, "input": 3, "setpoint": 3,
    "ref": 2, "req": 2, "steer": 3, "steering": 3, "throttle": 3, "effort": 2, "voltage": 1,
    "duty": 2, "pwm": 2, "torque_cmd": 3, "v1": 1, "heater": 2, "gasrate": 2,
}  # fmt: skip
_Y_WORDS = {
    "output": 3, "meas": 2, "measured": 2, "pose": 2, "state": 2, "speed": 3, "velocity": 1,
    "vel": 1, "position": 1, "angle": 2, "odom": 2, "imu": 1, "feedback": 3, "sensor": 2,
    "temperature": 1, "temp": 1, "co2": 2, "v2": 1, "motor_speed": 3,
}  # fmt: skip
# never a signal: stamps, covariance and layout fields, the simulator's truth, bookkeeping
_SKIP_FIELD = re.compile(
    r"(^|\.)(header|stamp|seq|layout|covariance|data_offset|stride|size|nanosec|sec)(\b|_|\[)"
    r"|covariance",
    re.IGNORECASE,
)
_SKIP_TOPIC = re.compile(r"^/?(tf|tf_static|rosout|parameter_events|truth)(/|$)", re.IGNORECASE)
_SKIP_COLUMN = re.compile(
    r"^(sigma|mode|truth|rho|x\d+|theta_\w+|ts|dt|index|time|timestamp|stamp|%time|__time)$",
    re.IGNORECASE,
)
_TOKEN = re.compile(r"[A-Za-z0-9]+")


@dataclass(frozen=True)
class Pick:
    u: str
    y: str
    time: str | None  # CSV: the time column (None: no time column); messages: "log"
    u_candidates: list[str]  # the others, likeliest first
    y_candidates: list[str]
    time_unit: str | None = None  # CSV: the numeric time column's unit when it is not s


def _tokens(path: str) -> list[str]:
    """Lower-case words of a path: `/turtle1/cmd_vel.linear.x` → turtle1, cmd, vel, linear, x,
    plus camelCase splits (`uEst` → u, est)."""
    spaced = re.sub(r"([a-z])([A-Z])", r"\1 \2", path)
    return [t.lower() for t in _TOKEN.findall(spaced.replace("_", " "))] + [
        t.lower() for t in re.findall(r"[A-Za-z0-9]+(?:_[A-Za-z0-9]+)*", path)
    ]


def _score(path: str, words: dict[str, int], exact: str, is_csv: bool, topic: str) -> int:
    toks = _tokens(path)
    s = sum(w for k, w in words.items() if k in toks)
    name = topic.strip("/").lower() if not is_csv else path.lower()
    if name == exact:
        s += 10
    elif is_csv and re.match(rf"^{exact}([^a-z]|$)", path) and not path[:2].isupper():
        s += 6  # uEst, u1, u_meas …
    elif is_csv and re.match(rf"^{exact}[A-Z]", path):
        s += 6
    return s


def candidates(info: LogInfo) -> list[tuple[str, str]]:
    """(path, topic) of every numeric signal that could be u or y, in listing order."""
    is_csv = info.format == "csv"
    time_col = info.details.get("time_column") if is_csv else None
    out: list[tuple[str, str]] = []
    for t in info.topics:
        if t.count < 2 or (not is_csv and _SKIP_TOPIC.search(t.name)):
            continue
        for f in t.numeric_fields:
            if is_csv:
                if f == time_col or _SKIP_COLUMN.match(f.strip()) or _SKIP_FIELD.search(f):
                    continue
            elif _SKIP_FIELD.search(f[len(t.name) :]):
                continue
            out.append((f, t.name))
    return out


def _common_prefix(a: str, b: str) -> int:
    k = 0
    while k < min(len(a), len(b)) and a[k] == b[k]:
        k += 1
    return k


def rank(info: LogInfo) -> tuple[list[str], list[str]]:
    """u candidates and y candidates, likeliest first (each list holds every candidate)."""
    is_csv = info.format == "csv"
    cands = candidates(info)
    order = {p: k for k, (p, _) in enumerate(cands)}
    su = {p: _score(p, _U_WORDS, "u", is_csv, t) for p, t in cands}
    sy = {p: _score(p, _Y_WORDS, "y", is_csv, t) for p, t in cands}
    us = sorted(order, key=lambda p: (-(su[p] - sy[p]), order[p]))
    ys = sorted(order, key=lambda p: (-(sy[p] - su[p]), order[p]))
    return us, ys


def pick_signals(info: LogInfo, u: str | None = None, y: str | None = None) -> Pick:
    """The likeliest (u, y) pair, or the given ones; the other candidates for the comments."""
    from slpv_cli.errors import LogError

    us, ys = rank(info)
    is_csv = info.format == "csv"
    time = info.details.get("time_column") if is_csv else "log"
    unit = info.details.get("time_unit")
    if u is None:
        if not us:
            raise LogError(f"{info.path}: no numeric signal to use as u (see `slpv inspect`)")
        u = us[0] if us[0] != y else (us[1] if len(us) > 1 else us[0])
    if y is None:
        left = [p for p in ys if p != u]
        if not left:
            raise LogError(
                f"{info.path}: only one numeric signal ({u}); slpv needs an input u and an "
                "output y (see `slpv inspect`)"
            )
        gap = {p: _score_gap(info, p) for p in left}
        top = max(gap.values())
        y = max(
            (p for p in left if gap[p] == top),
            key=lambda p: (_shared(p, u), _common_prefix(p, u), -left.index(p)),
        )
    return Pick(
        u=u,
        y=y,
        time=str(time) if time else None,
        u_candidates=[p for p in us if p not in (u, y)],
        y_candidates=[p for p in ys if p not in (u, y)],
        time_unit=unit if is_csv and time and unit in ("ms", "us", "ns") else None,
    )


def _score_gap(info: LogInfo, p: str) -> int:
    """y-ness minus u-ness of `p`."""
    is_csv = info.format == "csv"
    topic = next((t for q, t in candidates(info) if q == p), "")
    return _score(p, _Y_WORDS, "y", is_csv, topic) - _score(p, _U_WORDS, "u", is_csv, topic)


def _shared(a: str, b: str) -> int:
    """Words the two paths' fields share (`linear` in cmd_vel.linear.x, pose.linear_velocity)."""
    fa = set(_tokens(a.split(".", 1)[-1]))
    return len(fa & set(_tokens(b.split(".", 1)[-1])))
