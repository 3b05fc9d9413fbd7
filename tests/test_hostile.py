"""Hostile input: every malformed config gives exit 2 and one clear line, no run directory, no traceback.

The corpus lives in tests/data/hostile/; each file's first line says what the error must mention
(`# expect: ...`). A hypothesis test fuzzes config dicts: the result is a valid config or a
ConfigError, nothing else.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError
from typer.testing import CliRunner

from gpcbench.cli import app
from gpcbench.config import ExperimentConfig, config_from_dict, json_schema
from gpcbench.errors import ConfigError

CORPUS = Path(__file__).parent / "data" / "hostile"
FILES = sorted(CORPUS.iterdir())
SPECIAL = {"empty.yaml": "file is empty", "binary.yaml": "not UTF-8", "directory.yaml": "is a directory",
           "non-utf8.yaml": "not UTF-8"}
runner = CliRunner()


def expected_text(path: Path) -> str:
    if path.name in SPECIAL:
        return SPECIAL[path.name]
    first = path.read_text(encoding="utf-8").splitlines()[0]
    assert first.startswith("# expect: "), f"{path.name} has no '# expect:' line"
    return first[len("# expect: "):]


def test_corpus_is_large_enough() -> None:
    assert len(FILES) >= 30


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_hostile_config_exits_2_with_one_line(tmp_path: Path, path: Path) -> None:
    out = tmp_path / "runs"
    res = runner.invoke(app, ["run", str(path), "--out", str(out), "-q"])
    assert res.exit_code == 2, res.output
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, res.stderr
    assert str(path) in lines[0]
    assert expected_text(path) in lines[0]
    assert "Traceback" not in res.output
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("name", ["../escape", "a/b", "/abs", "..", ".hidden", "x" * 200, "sp ace"])
def test_run_names_that_escape_out_are_refused(tmp_path: Path, name: str) -> None:
    out = tmp_path / "runs"
    res = runner.invoke(app, ["run", "--out", str(out), "--name", name, "-q"])
    assert res.exit_code == 2
    assert "--name" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_out_that_is_a_file_is_refused(tmp_path: Path) -> None:
    target = tmp_path / "file"
    target.write_text("x")
    res = runner.invoke(app, ["run", "--out", str(target), "-q"])
    assert res.exit_code == 2 and "--out" in res.stderr


# ------------------------------------------------------------------ fuzzing
scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True),
                    st.text(max_size=8))
FIELDS = {
    "controller": ["type", "variant", "prediction_horizon", "control_horizon", "insensitivity_horizon",
                   "input_weight", "output_weight", "inputs", "linearization", "gain"],
    "plant": ["payload_mass", "gravity_model_error", "external_force", "current_lag", "mass_error"],
    "trajectory": ["type", "duration", "hold", "amplitude", "radius", "start", "end", "target"],
    "simulation": ["sample_time", "duration", "seed", "steady_state_window", "settle_time"],
    "robot": ["configuration", "gravity"],
}
values = st.one_of(scalars, st.lists(scalars, max_size=4),
                   st.sampled_from(["gpc", "psd", "absolute", "incremental", "line", "point", "circle", "s-curve",
                                    "file", "planned", "drives", "generalized", "horizontal", "vertical"]))


@st.composite
def config_dicts(draw) -> dict:
    data: dict = {}
    for section in draw(st.lists(st.sampled_from(sorted(FIELDS)), unique=True, max_size=4)):
        keys = draw(st.lists(st.sampled_from(FIELDS[section]), unique=True, max_size=4))
        data[section] = {key: draw(values) for key in keys}
    if draw(st.booleans()):
        data[draw(st.text(max_size=6))] = draw(values)
    return data


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(config_dicts())
def test_fuzzed_config_dicts_validate_or_raise_config_error(data: dict) -> None:
    try:
        cfg = config_from_dict(data, origin="fuzz.yaml")
    except ConfigError as exc:
        message = str(exc)
        assert message.startswith("fuzz.yaml: ") and "\n" not in message
        return
    assert isinstance(cfg, ExperimentConfig)
    # a valid config survives its own YAML round trip
    assert config_from_dict(yaml.safe_load(cfg.to_yaml())) == cfg


# ------------------------------------------------------------------ sweep files
SWEEPS = sorted((Path(__file__).parent / "data" / "hostile-sweeps").iterdir())


@pytest.mark.parametrize("path", SWEEPS, ids=lambda p: p.name)
def test_hostile_sweep_file_exits_2_with_one_line(tmp_path: Path, path: Path) -> None:
    out = tmp_path / "sweep"
    res = runner.invoke(app, ["sweep", str(path), "--out", str(out), "-q"])
    assert res.exit_code == 2, res.output
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, res.stderr
    assert expected_text(path) in lines[0]
    assert "Traceback" not in res.output
    assert not out.exists()


def test_corpus_of_configs_and_sweeps_is_large_enough() -> None:
    assert len(FILES) + len(SWEEPS) >= 30 and len(SWEEPS) >= 10


# ------------------------------------------------------------------ the JSON Schema against the corpus
#: pydantic's error types for a value outside a field's bounds.
RANGE_ERRORS = {"greater_than", "greater_than_equal", "less_than", "less_than_equal"}
#: The corpus files `validate` rejects for an out-of-range value of one field. Every other file is
#: not a range case: unreadable or not a mapping (binary, directory, empty, non-utf8, only-comment,
#: top-level-*, yaml-*, alias-bomb, python-tag), a wrong type, literal, pattern or unknown key
#: (bad-configuration, controller-*, external-force-string, gpc-field-on-psd, horizon-bool/-float/
#: -string, name-*, offsets-three, trajectory-unknown-type, unknown-*), a rule across fields
#: (nu-above-n, no-equals-n, plan-nmin-*, stiction-below-coulomb, weight-list-wrong-length,
#: window-too-long, too-many-steps, tiny-substep, planned-without-plan) or one that needs the robot
#: numerics or the file system (pose-/rotation-outside-workspace, trajectory-file-missing).
#: nan-sample-time is a range error for pydantic but is left out: NaN is no JSON number (RFC 8259)
#: and compares false with every bound, so no Draft 2020-12 keyword can refuse it.
RANGE_CASES = {
    "efficiency-above-one.yaml", "horizon-huge.yaml", "horizon-zero.yaml", "inf-duration.yaml",
    "negative-input-weight.yaml", "negative-mass.yaml", "negative-sample-time.yaml", "psd-negative-gain.yaml",
    "zero-lead.yaml",
}


def _range_case(path: Path) -> bool:
    """Tell whether the config models reject ``path`` only for values outside their bounds."""
    if path.is_dir():
        return False
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, yaml.YAMLError):
        return False
    if not isinstance(data, dict):
        return False
    try:
        ExperimentConfig.model_validate(data)
    except ValidationError as exc:
        errors = exc.errors(include_url=False)
        bounds = [e for e in errors if e["type"] in RANGE_ERRORS or "exceeds the supported maximum" in e["msg"]]
        # a union member's other arms (a list where a float fails) add type errors; one bound suffices
        return bool(bounds) and not any(isinstance(e.get("input"), float) and math.isnan(e["input"])
                                        for e in bounds)
    return False


def test_range_cases_are_the_corpus_files_rejected_for_a_bound() -> None:
    assert {p.name for p in FILES if _range_case(p)} == RANGE_CASES


@pytest.mark.parametrize("name", sorted(RANGE_CASES))
def test_json_schema_rejects_what_validate_rejects_for_range(name: str) -> None:
    jsonschema = pytest.importorskip("jsonschema")
    path = CORPUS / name
    res = runner.invoke(app, ["validate", str(path)])
    assert res.exit_code == 2
    validator = jsonschema.Draft202012Validator(json_schema())
    errors = list(validator.iter_errors(yaml.safe_load(path.read_text(encoding="utf-8"))))
    assert errors, f"the JSON Schema accepts {name}, which validate rejects"
    assert any(e.validator in ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum", "oneOf", "anyOf")
               for e in errors), [e.message for e in errors]


def test_json_schema_is_draft_2020_12_with_no_pydantic_keywords() -> None:
    jsonschema = pytest.importorskip("jsonschema")
    schema = json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    leaked: list[str] = []

    def walk(node: object, where: str) -> None:
        if isinstance(node, list):
            for i, item in enumerate(node):
                walk(item, f"{where}/{i}")
        elif isinstance(node, dict):
            for key, value in node.items():
                if key in ("properties", "$defs"):
                    for name, sub in value.items():
                        walk(sub, f"{where}/{key}/{name}")
                elif key not in ("default", "const", "enum", "discriminator", "required"):
                    if key in ("ge", "le", "gt", "lt", "allow_inf_nan", "strict"):
                        leaked.append(f"{where}/{key}")
                    walk(value, f"{where}/{key}")

    walk(schema, "#")
    assert not leaked, leaked[:5]
    # the bounds are there, under their JSON Schema names
    sim = schema["$defs"]["SimulationConfig"]["properties"]["sample_time"]
    assert (sim["minimum"], sim["maximum"]) == (1e-5, 10.0)
