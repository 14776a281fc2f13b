"""The wheel carries the schemas: the package's copy is what the code loads, the repository's
``schemas/`` is the copy users read, and the two must not drift apart."""

from __future__ import annotations

from importlib.resources import files

from conftest import SCHEMA_DIR


def test_repository_schemas_equal_the_packaged_ones() -> None:
    packaged = {
        p.name: p.read_bytes()
        for p in (files("slpv_cli") / "schemas").iterdir()
        if p.name.endswith(".json")
    }
    visible = {p.name: p.read_bytes() for p in SCHEMA_DIR.glob("*.json")}
    assert packaged, "slpv_cli/schemas/ holds no schema"
    assert sorted(packaged) == sorted(visible)
    for name, data in visible.items():
        assert packaged[name] == data, f"schemas/{name} differs from slpv_cli/schemas/{name}"
