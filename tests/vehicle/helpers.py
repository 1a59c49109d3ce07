"""Test helpers: a minimal valid vehicle document and a tiny TOML writer."""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any


def minimal_doc() -> dict[str, Any]:
    """A small valid vehicle: fuselage, one wing, a massless link and a tail plate."""
    return copy.deepcopy({
        "schema_version": 1,
        "name": "tiny",
        "reference": {"area": 0.1, "span": 0.5, "chord": 0.2},
        "stroke": {"frequency": 5.0, "amplitude": 0.5, "mean": 0.1},
        "bodies": [
            {"name": "fuselage", "mass": 0.2, "com": [0.0, 0.0, 0.0],
             "inertia": [[1e-4, 0, 0], [0, 2e-3, 0], [0, 0, 2e-3]]},
            {"name": "wing", "parent": "fuselage", "mass": 0.02, "com": [0.0, 0.1, 0.0],
             "inertia": [[2e-4, 0, 0], [0, 1e-4, 0], [0, 0, 3e-4]],
             "joint": {"axis": [-1.0, 0.0, 0.0], "origin": [0.0, 0.01, 0.0],
                       "role": "wing_right", "limits": [-1.0, 1.0]}},
            {"name": "link", "parent": "fuselage", "mass": 0, "com": [0, 0, 0],
             "inertia": [[0, 0, 0], [0, 0, 0], [0, 0, 0]],
             "joint": {"axis": [1, 0, 0], "origin": [-0.3, 0, 0], "role": "tail_roll"}},
            {"name": "tail", "parent": "link", "mass": 0.01, "com": [-0.05, 0, 0],
             "inertia": [[3e-5, 0, 0], [0, 3e-5, 0], [0, 0, 6e-5]],
             "joint": {"axis": [0, 1, 0], "origin": [0, 0, 0], "role": "tail_pitch",
                       "stiffness": 0.1, "damping": 0.01}},
        ],
    })


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def dumps(doc: dict[str, Any]) -> str:
    """Write ``doc`` as TOML (scalars, tables, arrays of tables with sub-tables)."""
    lines: list[str] = []
    tables, arrays = {}, {}
    for k, v in doc.items():
        if isinstance(v, dict):
            tables[k] = v
        elif _is_table_array(v):
            arrays[k] = v
        else:
            lines.append(f"{k} = {_value(v)}")
    for k, t in tables.items():
        lines.append(f"\n[{k}]")
        lines += [f"{kk} = {_value(vv)}" for kk, vv in t.items()]
    for k, items in arrays.items():
        for item in items:
            lines.append(f"\n[[{k}]]")
            subs = {kk: vv for kk, vv in item.items() if isinstance(vv, dict)}
            lines += [f"{kk} = {_value(vv)}" for kk, vv in item.items() if kk not in subs]
            for kk, sub in subs.items():
                lines.append(f"[{k}.{kk}]")
                lines += [f"{a} = {_value(b)}" for a, b in sub.items()]
    return "\n".join(lines) + "\n"


def write(tmp_path: Path, doc: dict[str, Any], name: str = "veh.toml") -> Path:
    path = tmp_path / name
    path.write_text(dumps(doc), encoding="utf-8")
    return path
