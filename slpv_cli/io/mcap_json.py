"""JSON messages of MCAP channels (encoding ``json``) → the columns of `ros.columns.Read`, so
the same policy applies as to ROS messages: a field missing or null in a message skips that
message for the signal (with a note); a message that is not JSON is skipped (with a note).
A time field is ``{sec, nanosec}`` (or ``secs`` / ``nsec`` / ``nsecs``) or a number of seconds.
"""

from __future__ import annotations

import contextlib
import json
from typing import Any

import numpy as np
import numpy.typing as npt

from slpv_cli.io.messages import NAME, SignalRequest, fields_text
from slpv_cli.io.ros import fields as rf
from slpv_cli.io.ros.columns import Block, Read, Want

_MISSING = object()


def json_fields(msg: Any) -> tuple[list[str], list[str], list[str]]:
    """(numeric, dynamic arrays, string) relative paths of one JSON message, with the array
    rule of `ros.fields.numeric_fields` (lists up to MAX_FIXED_EXPANDED expanded, else [0])."""
    numeric: list[str] = []
    dynamic: list[str] = []
    strings: list[str] = []

    def walk(v: Any, path: str, depth: int) -> None:
        if len(numeric) > 4 * rf.FIELD_CAP or depth > 12:
            return
        if isinstance(v, bool | int | float):
            numeric.append(path)
        elif isinstance(v, str):
            strings.append(path)
        elif isinstance(v, dict):
            for k, x in v.items():
                if isinstance(k, str) and NAME.match(k):
                    walk(x, f"{path}.{k}" if path else k, depth + 1)
        elif isinstance(v, list) and v:
            if len(v) <= rf.MAX_FIXED_EXPANDED:
                for i, x in enumerate(v):
                    walk(x, f"{path}[{i}]", depth + 1)
            else:
                dynamic.append(path)
                walk(v[0], f"{path}[0]", depth + 1)

    if isinstance(msg, dict):
        walk(msg, "", 0)
    return numeric, dynamic, strings


def _get(msg: Any, fields: tuple[str | int, ...]) -> Any:
    v = msg
    for f in fields:
        if isinstance(f, str):
            if not isinstance(v, dict) or f not in v:
                return _MISSING
        elif not isinstance(v, list) or f >= len(v):
            return _MISSING
        v = v[f]
    return v


class JsonRead(Read):
    """The `ros.columns.Read` of one JSON topic (planned on its first message)."""

    def __init__(self, where: str, topic: str, requests: list[SignalRequest]) -> None:
        super().__init__(where, topic, "JSON")
        self.requests = requests
        self.leaves: list[tuple[tuple[str | int, ...], bool]] = []  # (fields, label)

    def _leaf(self, fields: tuple[str | int, ...], label: bool) -> int:
        if (fields, label) not in self.leaves:
            self.leaves.append((fields, label))
            self.values.append([])
            self.valid.append([])
        return self.leaves.index((fields, label))

    def _plan(self, msgs: list[Any]) -> None:
        """Leaves and wants from the first block: a field no message of it holds is taken
        for a typo (an error listing the fields); types are checked on the first holder."""

        def held(fields: tuple[str | int, ...]) -> Any:
            return next((v for m in msgs if (v := _get(m, fields)) is not _MISSING), _MISSING)

        numeric, _, _ = json_fields(msgs[0])
        listing = rf.short_list([f"{self.name}.{p}" for p in numeric], 40) or "(none)"
        for req in self.requests:
            label = fields_text(req.path.fields)
            v = held(req.path.fields)
            if v is _MISSING:
                raise self._err(
                    f"{self.name} has no field '{label}' (JSON); the numeric fields of its first "
                    f"message: {listing}"
                )
            if isinstance(v, dict | list) or (req.kind != "label" and isinstance(v, str)):
                kind = {dict: "an object", list: "an array"}.get(type(v), "a string")
                raise self._err(
                    f"field {label} of {self.name} is {kind}, not "
                    + ("a string" if req.kind == "label" else "numeric")
                )
            value = self._leaf(req.path.fields, req.kind == "label")
            try:
                tf = rf.time_fields(req.time, self.name)
            except rf.PathError as err:
                raise self._err(f"{req.path}: {err}") from err
            if tf is None:
                self.wants.append(Want(req, value, [], False))
                continue
            t = held(tf)
            if t is _MISSING and req.time.strip() == "header":
                raise self._err(
                    f"{self.name} has no header (its first message has no header.stamp), so "
                    "time = 'header' cannot be used; use time = 'log' or a time field"
                )
            if isinstance(t, dict):
                sec = next((k for k in ("sec", "secs") if isinstance(t.get(k), int)), None)
                nsec = next(
                    (k for k in ("nanosec", "nsec", "nsecs") if isinstance(t.get(k), int)), None
                )
                if sec and nsec:
                    leaves = [self._leaf((*tf, sec), False), self._leaf((*tf, nsec), False)]
                    self.wants.append(Want(req, value, leaves, True))
                    continue
            elif isinstance(t, int | float) and not isinstance(t, bool):
                self.wants.append(Want(req, value, [self._leaf(tf, False)], False))
                continue
            raise self._err(
                f"time field {self.name}.{fields_text(tf)} is not a time ({{sec, nanosec}} or a "
                "number of seconds)"
            )

    def _loads(self, block: Block) -> list[Any]:
        payloads = [bytes(block.raw(i)) for i in range(block.size)]
        with contextlib.suppress(ValueError, UnicodeDecodeError):  # one call for the block
            msgs = json.loads(b"[" + b",".join(payloads) + b"]")
            if isinstance(msgs, list) and len(msgs) == len(payloads):
                return msgs
        out: list[Any] = []
        for p in payloads:
            try:
                out.append(json.loads(p))
            except (ValueError, UnicodeDecodeError):
                out.append(_MISSING)
                self.undecodable += 1
        return out

    def add(self, block: Block) -> None:
        msgs = self._loads(block)
        decoded = np.array([m is not _MISSING for m in msgs], dtype=np.bool_)
        if not self.wants and decoded.any():
            self._plan([m for m in msgs if m is not _MISSING])
            for j in range(len(self.leaves)):  # earlier blocks held no JSON at all
                self.values[j] = [np.full(t.size, np.nan) for t in self.times]
                self.valid[j] = [np.zeros(t.size, np.bool_) for t in self.times]
        for j, (fields, label) in enumerate(self.leaves):
            vals = [_get(m, fields) if m is not _MISSING else None for m in msgs]
            ok = np.array([v is not _MISSING and v is not None for v in vals], dtype=np.bool_)
            if label:
                col: npt.NDArray[Any] = np.array(
                    ["" if not k else str(v) for v, k in zip(vals, ok, strict=True)], dtype=object
                )
            else:
                nums = []
                for k, (v, good) in enumerate(zip(vals, ok, strict=True)):
                    if good and not isinstance(v, bool | int | float):
                        raise self._err(
                            f"field {fields_text(fields)} of {self.name} is {type(v).__name__} in "
                            f"message {k}, not numeric"
                        )
                    nums.append(float(v) if good and v is not None else np.nan)
                col = np.array(nums, dtype=np.float64)
            self.values[j].append(col)
            self.valid[j].append(ok)
        self.times.append(block.times)
        self.decoded.append(decoded)
