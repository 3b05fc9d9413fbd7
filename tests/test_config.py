"""Config models, loading, overrides, and the bad-input contract (exit 2, one line)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from pydantic import ValidationError
from typer.testing import CliRunner

import gpcbench
from gpcbench.cli import app
from gpcbench.config import ExperimentConfig, apply_overrides, default_config, json_schema, load_config
from gpcbench.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").rglob("*.yaml"))
EXPERIMENT_CONFIGS = [p for p in CONFIGS if "sweeps" not in p.parts]
runner = CliRunner()


def write(tmp_path: Path, text: str, name: str = "cfg.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("path", EXPERIMENT_CONFIGS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_shipped_config_validates(path: Path) -> None:
    cfg = load_config(path)
    assert isinstance(cfg, ExperimentConfig)


def test_builtin_default_is_the_paper_incremental_config() -> None:
    assert default_config() == load_config(ROOT / "configs/paper/incremental.yaml")
    cfg = default_config()
    assert cfg.controller.type == "gpc" and cfg.controller.variant == "incremental"
    assert cfg.trajectory.type == "s-curve" and cfg.robot.configuration == "vertical"


def test_paper_horizons() -> None:
    a = load_config(ROOT / "configs/paper/absolute.yaml").controller
    i = load_config(ROOT / "configs/paper/incremental.yaml").controller
    assert (a.prediction_horizon, a.nu, a.insensitivity_horizon) == (10, 10, 0)
    assert (i.prediction_horizon, i.nu, i.insensitivity_horizon) == (10, 9, 1)


def test_models_are_frozen() -> None:
    cfg = default_config()
    with pytest.raises(ValidationError):
        cfg.controller.prediction_horizon = 3  # type: ignore[misc]


def test_schema_is_valid_json_schema_and_documents_fields() -> None:
    schema = json_schema()
    json.dumps(schema)
    assert schema["type"] == "object"
    gpc = schema["$defs"]["GPCConfig"]["properties"]
    assert "N [samples]" in gpc["prediction_horizon"]["description"]
    assert "lambda_u" in gpc["input_weight"]["description"]
    # every field of every model carries a docstring (unit and symbol live there)
    for name, model in schema["$defs"].items():
        for field, spec in model.get("properties", {}).items():
            assert spec.get("description"), f"{name}.{field} has no description"


def test_schema_validates_shipped_configs() -> None:
    jsonschema = pytest.importorskip("jsonschema")
    schema = json_schema()
    for path in EXPERIMENT_CONFIGS:
        data = yaml.safe_load(path.read_text())
        jsonschema.validate(data, schema)


def test_schema_cli_prints_json() -> None:
    res = runner.invoke(app, ["schema"])
    assert res.exit_code == 0
    assert json.loads(res.stdout)["title"] == "gpcbench experiment"


def test_overrides_parse_values_with_yaml_and_revalidate(tmp_path: Path) -> None:
    path = ROOT / "configs/paper/incremental.yaml"
    cfg = load_config(path, ["controller.prediction_horizon=20", "plant.encoders.zero_offsets=[5e-4, 0, 0, 0]"])
    assert cfg.controller.prediction_horizon == 20
    assert cfg.plant.encoders.zero_offsets == (5e-4, 0.0, 0.0, 0.0)
    with pytest.raises(ConfigError, match="control_horizon"):
        load_config(path, ["controller.prediction_horizon=5"])  # Nu = 9 > N = 5
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        apply_overrides({}, ["controller.prediction_horizon"])
    with pytest.raises(ConfigError, match="not a section"):
        apply_overrides({"name": "x"}, ["name.sub=1"])


def test_public_api() -> None:
    cfg = gpcbench.load_config(ROOT / "configs/paper/absolute.yaml")
    assert cfg.controller.variant == "absolute"
    assert issubclass(gpcbench.ConfigError, ValueError)


# ------------------------------------------------------------------ bad configs, one per case
BASE = (ROOT / "configs/paper/incremental.yaml").read_text()


def _mutate(**sections) -> str:
    data = yaml.safe_load(BASE)
    for dotted, value in sections.items():
        node = data
        parts = dotted.split("__")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return yaml.safe_dump(data)


BAD_CASES = {
    "unknown-key": (_mutate(controller__prediction_horizonn=10), "controller.prediction_horizonn: unknown key"),
    "wrong-type": (_mutate(controller__prediction_horizon="ten"), "controller.prediction_horizon"),
    "negative-mass": (_mutate(robot__platform__mass=-3.0), "robot.platform.mass"),
    "nu-above-n": (_mutate(controller__control_horizon=12), "control_horizon (12) must not exceed"),
    "no-not-below-n": (_mutate(controller__insensitivity_horizon=10), "insensitivity_horizon"),
    "negative-weight": (_mutate(controller__input_weight=-1e-5), "controller.input_weight"),
    "pose-outside-workspace": (_mutate(trajectory__amplitude=0.2), "outside the workspace"),
    "unknown-controller-type": (_mutate(controller__type="lqr"), "controller"),
    "huge-horizon": (_mutate(controller__prediction_horizon=100000, controller__control_horizon=9),
                     "exceeds the supported maximum"),
    "bad-name": (_mutate(name="../escape"), "name"),
    "window-too-long": (_mutate(simulation__steady_state_window=100.0), "steady_state_window"),
    "nan-value": (BASE.replace("sample_time: 0.02", "sample_time: .nan"), "simulation.sample_time"),
    "syntax-error": ("controller: {type: gpc\nplant: [", "YAML syntax error"),
    "empty-file": ("", "file is empty"),
    "not-a-mapping": ("- 1\n- 2\n", "expected a YAML mapping"),
    "alias-bomb": ('a: &a ["x","x"]\nb: &b [*a,*a]\nc: &c [*b,*b]\n', "aliases"),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_config_exits_2_with_one_line(tmp_path: Path, case: str) -> None:
    text, expected = BAD_CASES[case]
    path = write(tmp_path, text)
    res = runner.invoke(app, ["validate", str(path)])
    assert res.exit_code == 2, res.output
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, res.stderr
    assert str(path) in lines[0]
    assert expected in lines[0]
    assert "Traceback" not in res.output


def test_bad_config_run_leaves_no_run_directory(tmp_path: Path) -> None:
    path = write(tmp_path, _mutate(controller__control_horizon=12))
    out = tmp_path / "runs"
    res = runner.invoke(app, ["run", str(path), "--out", str(out)])
    assert res.exit_code == 2
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("kind", ["missing", "directory", "non-utf8"])
def test_unreadable_config_paths(tmp_path: Path, kind: str) -> None:
    if kind == "missing":
        path, expected = tmp_path / "nope.yaml", "no such file"
    elif kind == "directory":
        path, expected = tmp_path, "is a directory"
    else:
        path, expected = tmp_path / "latin1.yaml", "not UTF-8"
        path.write_bytes(b"name: caf\xe9\n")
    res = runner.invoke(app, ["validate", str(path)])
    assert res.exit_code == 2
    assert expected in res.stderr and str(path) in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_bad_override_on_cli(tmp_path: Path) -> None:
    res = runner.invoke(app, ["validate", str(ROOT / "configs/paper/absolute.yaml"), "--set", "controller.nope=1"])
    assert res.exit_code == 2
    assert "controller.nope: unknown key" in res.stderr


def test_bad_run_name_refused(tmp_path: Path) -> None:
    res = runner.invoke(app, ["run", str(ROOT / "configs/paper/absolute.yaml"), "--out", str(tmp_path / "r"),
                              "--name", "../../etc"])
    assert res.exit_code == 2
    assert "--name" in res.stderr
    assert not (tmp_path / "r").exists()


def test_trajectory_paths_resolve_against_file_or_cwd(tmp_path: Path, monkeypatch) -> None:
    csv = "t,x,z,psi\n0,0,0,0\n1,0.01,0,0\n"
    (tmp_path / "cfgdir").mkdir()
    (tmp_path / "cfgdir" / "near.csv").write_text(csv)
    (tmp_path / "cwd.csv").write_text(csv)
    cfg_path = write(tmp_path / "cfgdir", "trajectory: {type: file, path: near.csv}\n")
    monkeypatch.chdir(tmp_path)
    assert load_config(cfg_path).trajectory.path == str(tmp_path / "cfgdir" / "near.csv")
    cfg = load_config(cfg_path, ["trajectory.path=cwd.csv"])
    assert cfg.trajectory.path == str(tmp_path / "cwd.csv")


# ------------------------------------------------------------------ messages that help
@pytest.mark.parametrize(("overrides", "expected"), [
    (["controller.prediction_horizn=20"],
     "controller.prediction_horizn: unknown key; did you mean 'prediction_horizon'?"),
    (["plant.frction.coulomb=1"], "plant.frction: unknown key; did you mean 'friction'?"),
    (["simulaton.duration=1"], "simulaton: unknown key; did you mean 'simulation'?"),
    (["robot.platform.mas=1"], "robot.platform.mas: unknown key; did you mean 'mass'?"),
    (["controller.observer.jerk=1"], "controller.observer.jerk: unknown key; did you mean 'jerk_std'?"),
])
def test_a_misspelt_key_gets_a_suggestion_from_its_own_level(overrides: list[str], expected: str) -> None:
    with pytest.raises(ConfigError) as info:
        load_config(ROOT / "configs/paper/incremental.yaml", overrides)
    assert str(info.value).endswith(expected)


def test_a_key_far_from_every_field_gets_no_suggestion() -> None:
    with pytest.raises(ConfigError) as info:
        load_config(ROOT / "configs/paper/incremental.yaml", ["controller.zzzzqqq=1"])
    assert str(info.value).endswith("controller.zzzzqqq: unknown key")


def test_switching_the_controller_type_says_to_replace_the_mapping() -> None:
    path = ROOT / "configs/paper/incremental.yaml"
    with pytest.raises(ConfigError) as info:
        load_config(path, ["controller.type=psd"])
    text = str(info.value)
    assert "type psd does not take the gpc settings" in text and "replace the whole controller mapping" in text
    assert "unknown key" not in text
    assert load_config(path, ["controller={type: psd}"]).controller.type == "psd"  # the advice works
    with pytest.raises(ConfigError, match="type gpc does not take the psd settings"):
        load_config(ROOT / "configs/paper/psd.yaml", ["controller.type=gpc"])


@pytest.mark.parametrize(("override", "expected"), [
    ("controller.input_weight=.inf", "controller.input_weight: must be a finite number (got inf)"),
    ("controller.input_weight=-1", "controller.input_weight: must be >= 0 (got -1)"),
    ("controller.output_weight=.nan", "controller.output_weight: must be a finite number (got nan)"),
    ("simulation.sample_time=100", "simulation.sample_time: must be <= 10 (got 100)"),
    ("controller.type=lqr", "controller: unknown type 'lqr'; expected 'gpc' or 'psd'"),
    ("robot.configuration=diagonal", "robot.configuration: expected 'vertical' or 'horizontal' (got 'diagonal')"),
    ("controller.prediction_horizon=ten", "controller.prediction_horizon: expected an integer (got 'ten')"),
])
def test_messages_are_in_the_users_terms(override: str, expected: str) -> None:
    with pytest.raises(ConfigError) as info:
        load_config(ROOT / "configs/paper/incremental.yaml", [override])
    text = str(info.value)
    assert text.endswith(expected), text
    for internal in ("Input should", "function-", "valid list", "valid tuple", "0x", "pydantic"):
        assert internal not in text


def test_validate_on_a_sweep_file_and_sweep_on_a_config_say_what_the_file_is() -> None:
    sweep_file = ROOT / "configs/sweeps/paper-horizons.yaml"
    config = ROOT / "configs/paper/psd.yaml"
    for command in (["validate", str(sweep_file)], ["run", str(sweep_file), "-q"]):
        res = runner.invoke(app, command)
        assert res.exit_code == 2
        assert "this is a sweep file" in res.stderr and f"gpcbench sweep {sweep_file}" in res.stderr
        assert "unknown key" not in res.stderr
    res = runner.invoke(app, ["sweep", str(config), "--dry-run"])
    assert res.exit_code == 2
    assert "this is an experiment config" in res.stderr and f"gpcbench run {config}" in res.stderr
