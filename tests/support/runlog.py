"""Shared helpers of the run.mcap tests: a run written on every topic, a schema checker."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from gpcbench.log import TOPICS, RunLogger, scene

ROOT = Path(__file__).resolve().parents[2]
JS_DIR = ROOT / "tests" / "js"
DT = 0.02
DT_NS = 20_000_000
A = B = 0.35
ARM, STROKE, MAX_FORCE = 0.55, 0.20, 160.0
NUMERIC_TOPICS = [t for t in TOPICS if t not in ("/log", "/tf", "/robot/scene")]
METADATA = {"seed": "7", "note": "hello-metadata"}
CONFIG = b"controller: {type: gpc}\n"


# --- helpers -------------------------------------------------------------------------------


def step_messages(k: int, rng: np.random.Generator) -> dict[str, dict]:
    """One step of every numeric topic, with numpy types, nulls and non-finite values."""
    t = k * DT
    v = rng.standard_normal(40)
    v[0] = np.nan if k % 5 == 1 else v[0]
    v[1] = np.inf if k % 7 == 2 else v[1]
    v[2] = -np.inf if k % 11 == 3 else v[2]
    pose = {"x": v[0], "z": v[1], "psi": float(v[2])}
    motion = {**pose, "vx": v[3], "vz": v[4], "omega": v[5], "ax": v[6], "az": v[7], "alpha": v[8]}
    commanded = v[26:30].copy()
    commanded[k % 4] = np.inf if k % 3 == 0 else commanded[k % 4]
    return {
        "/reference": {"t": t, **motion},
        "/state": {
            "t": t,
            **pose,
            "vx": v[3],
            "vz": v[4],
            "omega": v[5],
            "q": v[10:14],
            "dq": v[14:18].astype(np.float32),
        },
        "/measurement": {
            "t": t,
            "q": v[10:14].tolist(),
            **pose,
            "fk_residual": np.float32(abs(v[20])),
            "consistency_residual": None if k % 3 == 0 else v[21],
        },
        "/estimate": {"t": t, **motion},
        "/control/drive_force": {
            "t": t,
            "applied": v[22:26].tolist(),
            "commanded": commanded,
            "saturated": v[22:26] > 0.5,
            "internal_force": v[30],
        },
        "/tracking/error": {
            "t": t,
            "ex": v[0],
            "ez": v[1],
            "epsi": v[2],
            "position": float(np.hypot(v[0], v[1])),
            "rotation": abs(float(v[2])),
        },
        "/controller/stats": {
            "t": t,
            "cost": None if k % 4 == 0 else v[31],
            "step_time_us": 250 + k,
            "deadline_miss": np.bool_(k % 9 == 0),
            "stages": {
                "kinematics": 6.0 + v[34],
                "observer": np.nan,
                "composition": 1.5,
                "linearization": v[32],
                "discretization": 3,
                "prediction": np.float32(4.25),
                "solve": None if k % 2 else v[33],
            },
            "active_set": None if k % 3 else k % 5,
            "qp_iterations": None if k % 3 else k % 7,
        },
    }


def expected_columns(messages: list[dict]) -> dict[str, np.ndarray]:
    """Reference conversion: flatten, null and non-finite -> NaN, booleans stay booleans."""

    def flat(m, prefix=""):
        out = {}
        for key, value in m.items():
            if isinstance(value, dict):
                out.update(flat(value, f"{prefix}{key}."))
            else:
                out[prefix + key] = value
        return out

    rows = [flat(m) for m in messages]
    columns = {}
    for key in rows[0]:
        values = [r[key] for r in rows]
        if isinstance(values[0], bool | np.bool_) or (
            isinstance(values[0], np.ndarray) and values[0].dtype == bool
        ):
            columns[key] = np.array([np.asarray(v, dtype=bool) for v in values])
        else:
            arr = np.array([np.asarray(np.nan if v is None else v, dtype=float) for v in values])
            arr[~np.isfinite(arr)] = np.nan
            columns[key] = arr
    return columns


def write_run(path: Path, n: int) -> dict[str, list[dict]]:
    """Write n steps of every topic; return the numeric messages per topic."""
    rng = np.random.default_rng(0)
    written: dict[str, list[dict]] = {t: [] for t in NUMERIC_TOPICS}
    reference = np.c_[np.linspace(-0.08, 0.08, n), np.linspace(-0.1, 0.1, n)]
    with RunLogger(
        path,
        sample_time=DT,
        metadata=METADATA,
        attachments={"config.yaml": ("application/yaml", CONFIG)},
    ) as log:
        log.log_event(0, "INFO", "run started")
        for k in range(n):
            for topic, message in step_messages(k, rng).items():
                log.log(topic, k, message)
                written[topic].append(message)
            t_ns = k * DT_NS
            q = 0.05 * rng.standard_normal(4)
            x, z = reference[k]
            log.log("/tf", k, scene.frame_transform(t_ns, x, z, 0.01 * k))
            if k == 0:
                log.log("/robot/scene", k, scene.static_scene(t_ns, A, B, ARM, STROKE, reference))
            update = scene.dynamic_scene(t_ns, q, A, B, 100 * q, MAX_FORCE, reference[k])
            log.log("/robot/scene", k, update)
        log.log_event(n - 1, 4, "run ended", name="test", file="test_runlog.py", line=12)
    return written


def validate(instance, schema: dict, path: str = "$") -> list[str]:
    """Minimal JSON Schema check (type, const, oneOf, properties, required, items, bounds)."""
    if "oneOf" in schema:
        matches = [s for s in schema["oneOf"] if not validate(instance, s, path)]
        return (
            [] if len(matches) == 1 else [f"{path}: {instance!r} matches {len(matches)} of oneOf"]
        )
    if "const" in schema and instance != schema["const"]:
        return [f"{path}: {instance!r} != {schema['const']!r}"]
    kinds = schema.get("type")
    if kinds is not None:
        kinds = [kinds] if isinstance(kinds, str) else kinds
        checks = {
            "null": instance is None,
            "boolean": isinstance(instance, bool),
            "integer": isinstance(instance, int) and not isinstance(instance, bool),
            "number": isinstance(instance, int | float) and not isinstance(instance, bool),
            "string": isinstance(instance, str),
            "array": isinstance(instance, list),
            "object": isinstance(instance, dict),
        }
        if not any(checks[k] for k in kinds):
            return [f"{path}: {instance!r} is not {kinds}"]
    errors = []
    if isinstance(instance, dict):
        errors += [
            f"{path}: missing {key}" for key in schema.get("required", []) if key not in instance
        ]
        for key, sub in schema.get("properties", {}).items():
            if key in instance:
                errors += validate(instance[key], sub, f"{path}.{key}")
    if isinstance(instance, list):
        if not schema.get("minItems", 0) <= len(instance) <= schema.get("maxItems", math.inf):
            errors.append(f"{path}: {len(instance)} items")
        for i, item in enumerate(instance):
            errors += validate(item, schema.get("items", {}), f"{path}[{i}]")
    if isinstance(instance, int | float) and not isinstance(instance, bool):
        if not schema.get("minimum", -math.inf) <= instance <= schema.get("maximum", math.inf):
            errors.append(f"{path}: {instance} out of bounds")
    return errors


def raw_messages(path: Path):
    with open(path, "rb") as f:
        yield from make_reader(f, validate_crcs=True).iter_messages()


def flipped(src: Path, dst: Path, offset: int) -> Path:
    data = bytearray(src.read_bytes())
    data[offset] ^= 0x01
    dst.write_bytes(bytes(data))
    return dst


def make_run_file(tmp_path_factory) -> tuple[Path, dict[str, list[dict]]]:
    """A 40-step run.mcap on every topic, and the messages written (the ``run_file`` fixture)."""
    path = tmp_path_factory.mktemp("runlog") / "run.mcap"
    written = write_run(path, 40)
    return path, written


def messages_without_timing(path: Path) -> list:
    """Every message of a run.mcap as (topic, log time, decoded data), without measured timings.

    Two runs of one config differ only in what the controller measured (step time, deadline
    miss, stage times); everything else must be equal.
    """
    import json

    out = []
    with open(path, "rb") as handle:
        for _, channel, message in make_reader(handle).iter_messages(log_time_order=True):
            data = json.loads(message.data)
            if channel.topic == "/controller/stats":
                for key in ("step_time_us", "deadline_miss", "stages"):
                    data.pop(key)
            out.append((channel.topic, message.log_time, data))
    return out
