"""The analysis result is typed values all the way down: no `dict[str, Any]` (or bare dict)
field on `Analysis` or on any dataclass it holds."""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any

import numpy as np
import numpy.typing as npt
import polars as pl

import slpv_cli.analysis
import slpv_cli.config
import slpv_cli.ident.bound
import slpv_cli.ident.windowed_ls
import slpv_cli.modes.algorithm1
import slpv_cli.offline.estimate
import slpv_cli.sim.spec
import slpv_cli.types
from slpv_cli.analysis import Analysis


def _namespace() -> dict[str, Any]:
    ns: dict[str, Any] = {"np": np, "npt": npt, "pl": pl, "Any": Any}
    for mod in (
        slpv_cli.types,
        slpv_cli.sim.spec,
        slpv_cli.config,
        slpv_cli.ident.bound,
        slpv_cli.ident.windowed_ls,
        slpv_cli.modes.algorithm1,
        slpv_cli.offline.estimate,
        slpv_cli.analysis,
    ):
        ns |= vars(mod)
    return ns


def _untyped_dicts(cls: type, ns: dict[str, Any], seen: set[type], where: str) -> list[str]:
    if cls in seen:
        return []
    seen.add(cls)
    found: list[str] = []
    hints = typing.get_type_hints(cls, globalns=ns)
    for f in dataclasses.fields(cls):
        stack = [hints[f.name]]
        while stack:
            h = stack.pop()
            origin, args = typing.get_origin(h), typing.get_args(h)
            if h is dict or (origin is dict and (not args or Any in args or object in args)):
                found.append(f"{where}.{f.name}: {h}")
            if dataclasses.is_dataclass(h) and isinstance(h, type):
                found += _untyped_dicts(h, ns, seen, f"{where}.{f.name}")
            if origin in (list, tuple, dict, typing.Union, types.UnionType):
                stack += [a for a in args if a is not Ellipsis]
    return found


def test_no_untyped_dict_on_the_analysis_result() -> None:
    ns = _namespace()
    assert _untyped_dicts(Analysis, ns, set(), "Analysis") == []


def test_the_check_finds_an_untyped_dict() -> None:
    @dataclasses.dataclass
    class Inner:
        info: dict[str, Any]

    @dataclasses.dataclass
    class Outer:
        parts: list[Inner | None]
        counts: dict[str, int]

    ns = _namespace() | {"Inner": Inner, "Outer": Outer}
    assert _untyped_dicts(Outer, ns, set(), "Outer") == ["Outer.parts.info: dict[str, typing.Any]"]
