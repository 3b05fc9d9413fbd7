"""Structured and byte-level fuzzing of configs and sweep files (hypothesis).

Whatever the input, loading ends in a valid config (or sweep plan) or one ConfigError line naming
the origin — never another exception, a traceback, a hang or unbounded memory — and a config that
loads round-trips through its own config.yaml. ``make fuzz`` raises the example counts
(``GPCBENCH_FUZZ_EXAMPLES``).
"""

from __future__ import annotations

import os
from pathlib import Path

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gpcbench.config import config_from_dict, load_config
from gpcbench.config.load import parse_yaml
from gpcbench.errors import ConfigError
from gpcbench.sweep import sweep_from_dict

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = int(os.environ.get("GPCBENCH_FUZZ_EXAMPLES", "60"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
BASE = yaml.safe_load((ROOT / "configs" / "paper" / "incremental.yaml").read_text())

edge_floats = st.sampled_from([0.0, -0.0, 5e-324, 2.2e-308, 1e-12, 1e308, -1e308, float("inf"), float("-inf"),
                               float("nan"), 1e6, 7200.0, 7200.000001])
scalars = st.one_of(st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.floats(), edge_floats,
                    st.text(max_size=12))
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6),
                                                                                                inner, max_size=4),
                      max_leaves=12)


def _paths(node, prefix=()):
    if isinstance(node, dict):
        for key, value in node.items():
            yield (*prefix, key)
            yield from _paths(value, (*prefix, key))


PATHS = sorted(set(_paths(BASE)) | {("simulation", "settle_time"), ("simulation", "duration"), ("plan",),
                                     ("plan", "duration"), ("trajectory", "type"), ("controller", "type")})


def _set(tree: dict, path: tuple, value) -> dict:
    node = tree
    for part in path[:-1]:
        if not isinstance(node.get(part), dict):
            node[part] = {}
        node = node[part]
    node[path[-1]] = value
    return tree


@FUZZ
@given(st.lists(st.tuples(st.sampled_from(PATHS), values), min_size=1, max_size=4))
def test_mutated_config_trees_validate_or_raise_one_line(changes) -> None:
    tree = yaml.safe_load(yaml.safe_dump(BASE))
    for path, value in changes:
        _set(tree, path, value)
    try:
        cfg = config_from_dict(tree, origin="fuzz.yaml")
    except ConfigError as exc:
        text = str(exc)
        assert text.startswith("fuzz.yaml") and "\n" not in text and " at 0x" not in text
        return
    again = config_from_dict(parse_yaml(cfg.to_yaml(), "config.yaml"), origin="config.yaml")
    assert again.sha256() == cfg.sha256()


@FUZZ
@given(st.binary(max_size=64), st.integers(0, 2000), st.sampled_from(["insert", "replace", "truncate"]))
def test_byte_mutated_yaml_loads_or_raises_one_line(tmp_path_factory, blob: bytes, at: int, how: str) -> None:
    raw = (ROOT / "configs" / "paper" / "incremental.yaml").read_bytes()
    at = at % (len(raw) + 1)
    mutated = {"insert": raw[:at] + blob + raw[at:], "replace": raw[:at] + blob + raw[at + len(blob):],
               "truncate": raw[:at]}[how]
    path = tmp_path_factory.mktemp("y") / "m.yaml"
    path.write_bytes(mutated)
    try:
        load_config(path)
    except ConfigError as exc:
        assert str(exc).startswith(str(path)) and "\n" not in str(exc)


@FUZZ
@given(st.binary(max_size=32), st.integers(0, 400), st.sampled_from(["insert", "replace", "truncate"]))
def test_byte_mutated_trajectory_csv_loads_or_raises_one_line(tmp_path_factory, blob: bytes, at: int,
                                                              how: str) -> None:
    rows = ["t,x,z,psi"] + [f"{0.02 * i:.2f},{0.001 * i:.4f},0.0,0.0" for i in range(60)]
    raw = ("\n".join(rows) + "\n").encode()
    at = at % (len(raw) + 1)
    mutated = {"insert": raw[:at] + blob + raw[at:], "replace": raw[:at] + blob + raw[at + len(blob):],
               "truncate": raw[:at]}[how]
    folder = tmp_path_factory.mktemp("c")
    (folder / "t.csv").write_bytes(mutated)
    try:
        load_config({"trajectory": {"type": "file", "path": str(folder / "t.csv"), "hold": 0.5},
                     "simulation": {"steady_state_window": 0.2}})
    except ConfigError as exc:
        assert "\n" not in str(exc)


sweep_keys = st.sampled_from(["name", "base", "set", "grid", "zip", "seeds", "gates", "description", "extra"])


@FUZZ
@given(st.dictionaries(sweep_keys, values, max_size=6))
def test_fuzzed_sweep_files_expand_or_raise_one_line(data: dict) -> None:
    data.setdefault("base", {"trajectory": {"type": "point", "duration": 0.2, "hold": 0.2},
                             "simulation": {"steady_state_window": 0.1}})
    try:
        plan = sweep_from_dict(data, origin="s.yaml")
    except ConfigError as exc:
        assert str(exc).startswith("s.yaml") and "\n" not in str(exc) and " at 0x" not in str(exc)
        return
    assert len(plan.variants) >= 1
