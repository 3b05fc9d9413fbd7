"""run.mcap: writer/reader round trips, the checker, the Node reader and the scene messages."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import Writer

from gpcbench.control.gpc import STAGES
from gpcbench.errors import RunLogError
from gpcbench.log import TOPICS, RunLogger, encode_message, read_run, scene, topics
from gpcbench.tools.check_mcap import check_mcap, main

ROOT = Path(__file__).resolve().parents[1]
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
                "composition": 1.5,
                "linearization": v[32],
                "discretization": 3,
                "prediction": np.float32(4.25),
                "solve": None if k % 2 else v[33],
                "observer": np.nan,
            },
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


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("runlog") / "run.mcap"
    written = write_run(path, 40)
    return path, written


# --- writer and reader ---------------------------------------------------------------------


def test_topics_are_the_fixed_set_with_json_schemas():
    assert list(TOPICS) == [
        "/reference",
        "/state",
        "/measurement",
        "/estimate",
        "/control/drive_force",
        "/tracking/error",
        "/controller/stats",
        "/log",
        "/tf",
        "/robot/scene",
    ]
    for topic, entry in TOPICS.items():
        name, schema = entry.schema_name, entry.schema
        assert entry.name == topic
        assert schema["title"] == name and schema["type"] == "object"
        assert name.startswith(
            "foxglove." if topic in ("/log", "/tf", "/robot/scene") else "gpcbench."
        )
        json.dumps(schema, allow_nan=False)
    assert TOPICS["/tf"].schema_name == "foxglove.FrameTransform"
    assert TOPICS["/robot/scene"].schema_name == "foxglove.SceneUpdate"
    assert TOPICS["/log"].schema_name == "foxglove.Log"


def test_round_trip_matches_arrays_exactly(run_file):
    path, written = run_file
    run = read_run(path)
    assert set(run.topics) == set(NUMERIC_TOPICS)  # /tf and /robot/scene skipped by default
    for topic in NUMERIC_TOPICS:
        want = expected_columns(written[topic])
        got = run.topics[topic]
        assert list(got) == list(want), topic
        for key, expected in want.items():
            assert got[key].dtype == expected.dtype, (topic, key)
            np.testing.assert_array_equal(got[key], expected, err_msg=f"{topic} {key}")
    stats = run.topics["/controller/stats"]
    assert np.isnan(stats["cost"][0]) and np.isnan(stats["stages.observer"]).all()
    assert run.topics["/state"]["q"].shape == (40, 4)
    assert run.topics["/control/drive_force"]["saturated"].dtype == bool


def test_every_message_matches_its_schema(run_file):
    path, _ = run_file
    for schema, channel, message in raw_messages(path):
        assert schema.name == TOPICS[channel.topic].schema_name
        assert json.loads(schema.data) == TOPICS[channel.topic].schema
        errors = validate(json.loads(message.data), TOPICS[channel.topic].schema)
        assert not errors, (channel.topic, errors[:3])


def test_non_finite_values_are_written_as_null(run_file):
    path, _ = run_file

    def reject(token):
        raise AssertionError(f"non-JSON token {token}")

    for _, channel, message in raw_messages(path):
        assert channel.message_encoding == "json"
        assert b"NaN" not in message.data and b"Infinity" not in message.data
        json.loads(message.data, parse_constant=reject)
    assert b"NaN" not in path.read_bytes()


def test_log_times_are_integer_multiples_of_the_sample_time(run_file, tmp_path):
    path, _ = run_file
    run = read_run(path)
    for topic in NUMERIC_TOPICS:
        np.testing.assert_array_equal(run.log_time_ns[topic], np.arange(40, dtype=np.int64) * DT_NS)
    # 0.1 s is not a binary fraction: the step count multiplies the rounded integer, no drift.
    with RunLogger(tmp_path / "dt.mcap", sample_time=0.1, metadata={}) as log:
        for k in (0, 1, 3, 10**6):
            log.log("/tracking/error", k, {"t": k * 0.1})
    times = [m.log_time for _, _, m in raw_messages(tmp_path / "dt.mcap")]
    seqs = [m.sequence for _, _, m in raw_messages(tmp_path / "dt.mcap")]
    assert times == [0, 100_000_000, 300_000_000, 10**6 * 100_000_000]
    assert seqs == [0, 1, 3, 10**6]
    assert all(m.publish_time == m.log_time for _, _, m in raw_messages(tmp_path / "dt.mcap"))


def test_metadata_attachments_and_events(run_file):
    path, _ = run_file
    run = read_run(path)
    assert run.metadata == {"gpcbench.run": {"sample_time_ns": str(DT_NS), **METADATA}}
    assert run.attachments == {"config.yaml": CONFIG}
    assert run.events == [
        {
            "timestamp": {"sec": 0, "nsec": 0},
            "level": 2,
            "message": "run started",
            "name": "gpcbench",
            "file": "",
            "line": 0,
        },
        {
            "timestamp": {"sec": 0, "nsec": 780_000_000},
            "level": 4,
            "message": "run ended",
            "name": "test",
            "file": "test_runlog.py",
            "line": 12,
        },
    ]


def test_scene_topics_are_read_on_request(run_file):
    path, _ = run_file
    run = read_run(path, topics=["/tf", "/robot/scene"])
    assert set(run.topics) == {"/tf", "/robot/scene"}
    tf = run.topics["/tf"]
    np.testing.assert_array_equal(tf["translation.x"], np.linspace(-0.08, 0.08, 40))
    np.testing.assert_array_equal(tf["timestamp.nsec"], (np.arange(40) * DT_NS) % 10**9)
    assert len(run.topics["/robot/scene"]["entities"]) == 41  # static + 40 dynamic
    with pytest.raises(RunLogError, match=r"no channel for topic\(s\) /nope"):
        read_run(path, topics=["/nope"])


def test_message_counts(run_file, tmp_path):
    with RunLogger(tmp_path / "c.mcap", sample_time=DT, metadata={}) as log:
        log.log("/state", 0, {"t": 0.0})
        log.log("/state", 1, {"t": DT})
        log.log_event(1, "warning", "x")
    assert log.message_counts["/state"] == 2 and log.message_counts["/log"] == 1
    assert sum(log.message_counts.values()) == 3


def test_empty_run_has_columns_shaped_by_the_schema(tmp_path):
    with RunLogger(tmp_path / "empty.mcap", sample_time=DT, metadata={}):
        pass
    run = read_run(tmp_path / "empty.mcap")
    assert run.topics["/state"]["q"].shape == (0, 4)
    assert run.topics["/control/drive_force"]["saturated"].dtype == bool
    assert run.topics["/controller/stats"]["stages.solve"].shape == (0,)
    assert run.log_time_ns["/state"].shape == (0,)


def test_bad_arguments_raise(tmp_path):
    with pytest.raises(ValueError, match="sample_time"):
        RunLogger(tmp_path / "x.mcap", sample_time=0.0, metadata={})
    with pytest.raises(TypeError, match="metadata"):
        RunLogger(tmp_path / "x.mcap", sample_time=DT, metadata={"seed": 1})
    with pytest.raises(TypeError, match="attachment"):
        RunLogger(tmp_path / "x.mcap", sample_time=DT, metadata={}, attachments={"a": b"x"})
    with RunLogger(tmp_path / "x.mcap", sample_time=DT, metadata={}) as log:
        with pytest.raises(ValueError, match="unknown topic '/nope'"):
            log.log("/nope", 0, {"t": 0.0})
        with pytest.raises(ValueError, match="step must be >= 0"):
            log.log("/state", -1, {"t": 0.0})
        with pytest.raises(TypeError):
            log.log("/state", 1.5, {"t": 0.0})
        with pytest.raises(TypeError, match="/state step 0"):
            log.log("/state", 0, {"t": object()})
        with pytest.raises(ValueError, match="log level"):
            log.log_event(0, "LOUD", "x")
        with pytest.raises(ValueError, match="log level"):
            log.log_event(0, 9, "x")
    log.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        log.log("/state", 0, {"t": 0.0})


def test_exception_inside_with_still_leaves_a_finished_file(tmp_path):
    path = tmp_path / "crash.mcap"
    with pytest.raises(ZeroDivisionError):
        with RunLogger(
            path,
            sample_time=DT,
            metadata={"status": "running"},
            attachments={"config.yaml": ("application/yaml", CONFIG)},
        ) as log:
            for k in range(25):
                log.log("/tracking/error", k, {"t": k * DT, "position": 1.0 / (25 - k)})
            _ = 1 / 0
    assert check_mcap(path) == []
    run = read_run(path)
    assert run.topics["/tracking/error"]["position"].shape == (25,)
    assert run.metadata["gpcbench.run"]["status"] == "running"


def test_topic_builders_make_the_schema_s_fields_in_order():
    rng = np.random.default_rng(3)
    v = rng.standard_normal(20)
    messages = {
        "/reference": topics.reference(0.1, v[0:3], v[3:6], v[6:9]),
        "/state": topics.state(0.1, v[0:3], v[3:6], v[9:13], v[13:17]),
        "/measurement": topics.measurement(0.1, v[9:13], v[0:3], 1e-9, None),
        "/estimate": topics.estimate(0.1, v[0:12]),
        "/control/drive_force": topics.drive_force(0.1, v[9:13], v[13:17], v[9:13] > 0, 3.0),
        "/tracking/error": topics.tracking_error(0.1, v[0:3], v[3:6]),
        "/controller/stats": topics.controller_stats(0.1, None, 2e-4, 0.02, {"solve": 1e-4}, 5e-6),
    }
    for name, message in messages.items():
        topic = TOPICS[name]
        assert tuple(message) == topic.fields, name
        assert not validate(json.loads(encode_message(message)), topic.schema), name
    stats = messages["/controller/stats"]
    assert list(stats["stages"]) == list(topics.STATS_STAGES)
    assert stats["stages"]["solve"] == pytest.approx(100.0) and stats["stages"]["prediction"] is None
    assert stats["step_time_us"] == pytest.approx(200.0) and stats["deadline_miss"] is False
    error = messages["/tracking/error"]
    assert error["ex"] == v[0] - v[3] and error["position"] == pytest.approx(np.hypot(v[0] - v[3], v[1] - v[4]))
    assert topics.STATS_STAGES == (*STAGES, "observer")
    assert topics.controller_stats.field("stages.solve") == "stages.solve"
    with pytest.raises(KeyError, match="/controller/stats has no field 'stages.nope'"):
        topics.controller_stats.field("stages.nope")
    with pytest.raises(ValueError):  # a builder giving fewer values than the schema has fields
        topics.estimate(0.1, v[0:5])


def test_log_writes_encoded_bytes_as_they_are(tmp_path):
    path = tmp_path / "run.mcap"
    data = scene.frame_transform_json(0, 0.01, 0.02, 0.1)
    with RunLogger(path, sample_time=DT, metadata={}) as log:
        log.log("/tf", 0, data)
        log.log("/tf", 1, scene.frame_transform(DT_NS, 0.01, 0.02, 0.1))
    (_, _, first), (_, _, second) = list(raw_messages(path))
    assert first.data == data
    assert json.loads(second.data)["timestamp"] == {"sec": 0, "nsec": DT_NS}


def test_read_run_takes_a_run_directory_or_its_file(tmp_path, run_file):
    good, _ = run_file
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    shutil.copy(good, run_dir / "run.mcap")
    from_dir, from_file = read_run(run_dir), read_run(run_dir / "run.mcap")
    assert set(from_dir.topics) == set(from_file.topics) and from_dir.metadata == from_file.metadata
    np.testing.assert_array_equal(from_dir.topics["/state"]["q"], from_file.topics["/state"]["q"])
    plan_dir = tmp_path / "plan"
    plan_dir.mkdir()
    shutil.copy(good, plan_dir / "plan.mcap")
    assert read_run(plan_dir).metadata == from_file.metadata
    (tmp_path / "empty").mkdir()
    for path, pattern in ((tmp_path / "empty", "empty/run.mcap: no such file"),
                          (tmp_path / "nowhere", "nowhere: no such file")):
        with pytest.raises(RunLogError, match=pattern) as info:
            read_run(path)
        assert "\n" not in str(info.value)


def test_read_run_errors_are_one_line_and_name_the_file(tmp_path, run_file):
    good, _ = run_file
    data = good.read_bytes()
    (tmp_path / "empty.mcap").write_bytes(b"")
    (tmp_path / "text.mcap").write_text("controller: gpc\n")
    (tmp_path / "half.mcap").write_bytes(data[: len(data) // 2])
    (tmp_path / "nofooter.mcap").write_bytes(data[:-20])
    flipped(good, tmp_path / "flip.mcap", len(data) // 3)
    flipped(good, tmp_path / "flip_summary.mcap", data.rindex(b"gpcbench.Reference"))
    cases = {
        "missing.mcap": "no such file",
        "empty.mcap": "file is empty",
        "text.mcap": "not an MCAP file",
        "half.mcap": "truncated",
        "nofooter.mcap": "truncated",
        "flip.mcap": "unreadable MCAP file|CRC",
        "flip_summary.mcap": "CRC",
    }
    for name, pattern in cases.items():
        with pytest.raises(RunLogError, match=pattern) as info:
            read_run(tmp_path / name)
        message = str(info.value)
        assert name in message and "\n" not in message, message


def test_an_unfinished_file_is_rejected(tmp_path):
    # What a crash before finish() leaves: the records so far, no summary, no footer.
    path = tmp_path / "crashed.mcap"
    with open(path, "wb") as f:
        writer = Writer(f, use_chunking=False)
        writer.start()
        channel = writer.register_channel("/state", "json", 0)
        writer.add_message(channel, log_time=0, publish_time=0, data=b'{"t":0}')
        # no writer.finish()
    with pytest.raises(RunLogError, match="truncated"):
        read_run(path)
    assert any("truncated" in p or "Footer" in p for p in check_mcap(path))


# --- checker -------------------------------------------------------------------------------


def test_check_mcap_passes_a_good_file(run_file):
    path, _ = run_file
    assert check_mcap(path, expect_topics=list(TOPICS)) == []


def test_check_mcap_catches_a_flipped_byte_and_truncation(run_file, tmp_path):
    path, _ = run_file
    data = path.read_bytes()
    problems = check_mcap(flipped(path, tmp_path / "flip.mcap", len(data) // 3))
    assert any("CRC" in p or "decompress" in p for p in problems), problems
    problems = check_mcap(
        flipped(path, tmp_path / "flip2.mcap", data.rindex(b"gpcbench.Reference"))
    )
    assert "summary section fails its CRC (file corrupted)" in problems
    (tmp_path / "half.mcap").write_bytes(data[: len(data) // 2])
    problems = check_mcap(tmp_path / "half.mcap")
    assert "no Footer record (file truncated)" in problems
    assert any("runs past the end" in p for p in problems)
    assert check_mcap(tmp_path / "missing.mcap") == ["cannot read file: No such file or directory"]


def test_flipping_any_byte_is_detected(tmp_path):
    # A small file, and a sample of positions over every record: headers, chunks, summary, footer.
    good = tmp_path / "small.mcap"
    with RunLogger(
        good,
        sample_time=DT,
        metadata={"a": "b"},
        attachments={"c.yaml": ("application/yaml", b"x: 1\n")},
    ) as log:
        for k in range(3):
            log.log("/tracking/error", k, {"t": k * DT, "ex": 0.1, "ez": None})
        log.log_event(1, "INFO", "hello")
    data = good.read_bytes()
    rng = np.random.default_rng(1)
    for offset in rng.choice(len(data), size=150, replace=False):
        bad = flipped(good, tmp_path / "bad.mcap", int(offset))
        assert check_mcap(bad), f"flip at {offset} not detected by check_mcap"
        with pytest.raises(RunLogError):
            read_run(bad)


def test_check_mcap_catches_nan_tokens_and_missing_records(tmp_path):
    path = tmp_path / "nan.mcap"
    with open(path, "wb") as f:
        writer = Writer(f, enable_data_crcs=True)
        writer.start()
        schema = writer.register_schema("gpcbench.X", "jsonschema", b'{"type":"object"}')
        channel = writer.register_channel("/x", "json", schema)
        writer.add_message(channel, log_time=0, publish_time=0, data=b'{"t":0.0,"v":NaN}')
        writer.add_message(channel, log_time=1, publish_time=1, data=b'{"t":1.0,"v":1}')
        writer.finish()
    problems = check_mcap(path, expect_topics=["/x", "/y"])
    assert any("channel 1 (/x): 1 message(s) are not valid JSON" in p for p in problems), problems
    assert "no Metadata record" in problems and "no Attachment record" in problems
    assert "expected topic /y has no channel" in problems


def test_check_mcap_cli(run_file, tmp_path, capsys):
    path, _ = run_file
    assert main([str(path), "--expect-topics", "/state,/tf"]) == 0
    assert capsys.readouterr().out.startswith(f"{path}: OK (")
    bad = flipped(path, tmp_path / "bad.mcap", path.read_bytes().rindex(b"gpcbench.Reference"))
    assert main([str(path), str(bad), "--expect-topics", "/nope"]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert f"{path}: expected topic /nope has no channel" in lines
    assert f"{bad}: summary section fails its CRC (file corrupted)" in lines
    assert all(line.startswith((str(path), str(bad))) for line in lines)


# --- the independent TypeScript reader -----------------------------------------------------


def _node_missing() -> str | None:
    if shutil.which("node") is None:
        return "node is not installed"
    if not (JS_DIR / "node_modules" / "@mcap" / "core").is_dir():
        return "tests/js/node_modules is missing (run `npm install` in tests/js)"
    return None


def run_validate_js(path: Path) -> tuple[int, dict]:
    proc = subprocess.run(
        ["node", str(JS_DIR / "validate.mjs"), str(path), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    return proc.returncode, json.loads(proc.stdout)


@pytest.mark.node
@pytest.mark.skipif(_node_missing() is not None, reason=_node_missing() or "")
def test_node_reader_accepts_a_run_and_rejects_damage(run_file, tmp_path):
    path, _ = run_file
    code, result = run_validate_js(path)
    assert code == 0 and result["ok"], result["errors"]
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    counts, channels = summary.statistics.channel_message_counts, summary.channels
    assert result["channels"] == {channels[cid].topic: n for cid, n in counts.items()}
    assert result["channels"]["/tf"] == 40 and result["channels"]["/robot/scene"] == 41
    assert result["metadata"] == 1 and result["attachments"] == 1
    data = path.read_bytes()
    # A byte of the metadata record: only the data-section CRC covers it.
    code, result = run_validate_js(
        flipped(path, tmp_path / "meta.mcap", data.index(b"hello-metadata"))
    )
    assert code == 1 and "stream: data section fails its CRC" in result["errors"]
    (tmp_path / "half.mcap").write_bytes(data[: len(data) // 2])
    code, result = run_validate_js(tmp_path / "half.mcap")
    assert code == 1 and not result["ok"]


@pytest.mark.node
@pytest.mark.skipif(_node_missing() is not None, reason=_node_missing() or "")
def test_node_reader_rejects_nan_tokens(tmp_path):
    path = tmp_path / "nan.mcap"
    with open(path, "wb") as f:
        writer = Writer(f, enable_data_crcs=True)
        writer.start()
        channel = writer.register_channel("/x", "json", 0)
        writer.add_message(channel, log_time=0, publish_time=0, data=b'{"v":NaN}')
        writer.add_metadata("m", {"a": "b"})
        writer.add_attachment(0, 0, "a.txt", "text/plain", b"a")
        writer.finish()
    code, result = run_validate_js(path)
    assert code == 1 and any(e.startswith("json: 1 message(s) on /x") for e in result["errors"])


# --- encoding ------------------------------------------------------------------------------

_leaf = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.text(max_size=5),
    st.floats(allow_nan=True, allow_infinity=True),
)
_tree = st.recursive(
    _leaf,
    lambda kids: (
        st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=4), kids, max_size=4)
    ),
    max_leaves=20,
)


def _strip(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


@settings(max_examples=200, deadline=None)
@given(_tree)
def test_encode_message_is_strict_json_with_nulls(tree):
    def reject(token):
        raise AssertionError(token)

    assert json.loads(encode_message({"v": tree}), parse_constant=reject) == {"v": _strip(tree)}


def test_encode_message_converts_numpy():
    message = {
        "a": np.float32(0.5),
        "b": np.arange(3),
        "c": np.array([1.0, np.nan, -np.inf]),
        "d": np.bool_(True),
        "e": (np.int64(2), np.float64(np.inf)),
        "f": {"g": np.float16(1)},
    }
    assert json.loads(encode_message(message)) == {
        "a": 0.5,
        "b": [0, 1, 2],
        "c": [1.0, None, None],
        "d": True,
        "e": [2, None],
        "f": {"g": 1.0},
    }


# --- scene ---------------------------------------------------------------------------------


def test_carriage_positions_follow_the_drive_layout():
    q = [0.01, -0.02, 0.03, -0.04]
    np.testing.assert_array_equal(
        scene.carriage_positions(q, A, B), [[-A, 0.01], [A, -0.02], [0.03, B], [-0.04, -B]]
    )
    update = scene.dynamic_scene(
        1_500_000_000, q, A, B, [0.0, 80.0, -160.0, 1e4], MAX_FORCE, [0.02, -0.03]
    )
    carriages, ref_now = update["entities"]
    assert (carriages["id"], ref_now["id"]) == ("carriages", "ref_now")
    assert carriages["timestamp"] == {"sec": 1, "nsec": 500_000_000}
    positions = [
        (c["pose"]["position"]["x"], c["pose"]["position"]["y"], c["pose"]["position"]["z"])
        for c in carriages["cubes"]
    ]
    assert positions == [(-A, 0.0, 0.01), (A, 0.0, -0.02), (0.03, 0.0, B), (-0.04, 0.0, -B)]
    colors = [(c["color"]["r"], c["color"]["g"]) for c in carriages["cubes"]]
    assert colors == [(0.0, 1.0), (0.5, 0.5), (1.0, 0.0), (1.0, 0.0)]  # green -> red, clipped
    assert ref_now["spheres"][0]["pose"]["position"] == {"x": 0.02, "y": 0.0, "z": -0.03}
    assert carriages["lifetime"] == {"sec": 0, "nsec": 0}  # replaced by id each step
    assert not validate(update, TOPICS["/robot/scene"].schema)
    with pytest.raises(ValueError, match="q must have 4 elements"):
        scene.dynamic_scene(0, [0.0] * 3, A, B, [0.0] * 4, MAX_FORCE, [0.0, 0.0])


def _rotate(q, v):
    """Rotate vector v by unit quaternion q = (x, y, z, w)."""
    u, w = np.array(q[:3]), q[3]
    return v + 2 * w * np.cross(u, v) + 2 * np.cross(u, np.cross(u, v))


@pytest.mark.parametrize("psi", [0.0, 0.1, -0.17, math.pi / 2, 3.0])
def test_frame_transform_sign_convention(psi):
    tf = scene.frame_transform(2_020_000_000, 0.05, -0.03, psi)
    assert tf["timestamp"] == {"sec": 2, "nsec": 20_000_000}
    assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("world", "platform")
    assert tf["translation"] == {"x": 0.05, "y": 0.0, "z": -0.03}
    r = tf["rotation"]
    q = (r["x"], r["y"], r["z"], r["w"])
    assert math.isclose(math.fsum(c * c for c in q), 1.0, rel_tol=1e-15)
    assert r["x"] == r["z"] == 0.0 and r["y"] == -math.sin(psi / 2)
    # psi turns the platform's local +x toward world +z (counterclockwise in the x-z plane).
    c, s = math.cos(psi), math.sin(psi)
    np.testing.assert_allclose(_rotate(q, np.array([1.0, 0, 0])), [c, 0, s], atol=1e-15)
    np.testing.assert_allclose(_rotate(q, np.array([0, 0, 1.0])), [-s, 0, c], atol=1e-15)
    np.testing.assert_allclose(_rotate(q, np.array([0, 1.0, 0])), [0, 1, 0], atol=1e-15)
    assert not validate(tf, TOPICS["/tf"].schema)


def test_static_scene_entities():
    path = np.c_[np.linspace(0, 0.1, 7), np.zeros(7)]
    update = scene.static_scene(0, A, B, ARM, STROKE, path)
    entities = {e["id"]: e for e in update["entities"]}
    assert list(entities) == ["guides", "workspace", "reference", "platform"]
    guides = entities["guides"]["lines"][0]
    assert guides["type"] == scene.LINE_LIST and len(guides["points"]) == 8
    xz = [(p["x"], p["z"]) for p in guides["points"]]
    assert xz[:4] == [(-A, -STROKE), (-A, STROKE), (A, -STROKE), (A, STROKE)]
    assert xz[4:] == [(-STROKE, B), (STROKE, B), (-STROKE, -B), (STROKE, -B)]
    box = entities["workspace"]["lines"][0]
    assert box["type"] == scene.LINE_LOOP and {abs(p["x"]) for p in box["points"]} == {0.12}
    strip = entities["reference"]["lines"][0]
    assert strip["type"] == scene.LINE_STRIP and len(strip["points"]) == 7
    platform = entities["platform"]
    assert platform["frame_id"] == "platform" and platform["frame_locked"] is True
    arms = [(p["x"], p["z"]) for p in platform["lines"][0]["points"]]
    assert arms == [(-ARM, 0.0), (ARM, 0.0), (0.0, -ARM), (0.0, ARM)]
    assert all(e["frame_id"] == "world" for i, e in entities.items() if i != "platform")
    assert not validate(update, TOPICS["/robot/scene"].schema)
    with pytest.raises(ValueError, match=r"shape \(n, 2\)"):
        scene.static_scene(0, A, B, ARM, STROKE, np.zeros(3))


# --- Foxglove layout -----------------------------------------------------------------------


def _panels(node):
    if node.get("type") == "panel":
        yield node
    for item in node.get("items", []):
        yield from _panels(item["content"])


def test_layout_refers_to_logged_fields():
    layout = json.loads((ROOT / "configs" / "foxglove" / "layout.json").read_text())
    panels = list(_panels(layout["content"]))
    three_d = next(p for p in panels if p["panelType"] == "ThreeDee")["config"]
    assert three_d["followTf"] == "world"
    assert all(three_d["topics"][t]["visible"] for t in ("/robot/scene", "/tf"))
    # phi 90 deg and theta 0: the camera is on -y looking along +y at the x-z plane.
    assert (three_d["cameraState"]["phi"], three_d["cameraState"]["thetaOffset"]) == (90, 0)
    paths = [
        p[key]
        for panel in panels
        if panel["panelType"] == "Plot"
        for p in panel["config"]["paths"]
        for key in ("value", "xValuePath")
        if key in p
    ]
    for message_path in paths:
        topic = next(
            t for t in sorted(TOPICS, key=len, reverse=True) if message_path.startswith(t + ".")
        )
        schema = TOPICS[topic].schema
        for part in message_path[len(topic) + 1 :].replace("[", ".[").split("."):
            schema = schema["items"] if part.startswith("[") else schema["properties"][part]
        assert "number" in schema["type"], message_path
    for needed in (
        "/tracking/error.position",
        "/tracking/error.rotation",
        "/tracking/error.ex",
        "/tracking/error.ez",
        "/controller/stats.cost",
        "/controller/stats.step_time_us",
        *(f"/control/drive_force.applied[{i}]" for i in range(4)),
    ):
        assert needed in paths


# --- cost (printed, not asserted) ----------------------------------------------------------


def test_print_logging_cost(tmp_path, capsys):
    path = tmp_path / "perf.mcap"
    rng = np.random.default_rng(0)
    steps = [step_messages(k, rng) for k in range(3000)]
    reference = np.zeros((3000, 2))
    t0 = time.perf_counter()
    with RunLogger(
        path, sample_time=DT, metadata={}, attachments={"c": ("text/plain", b"")}
    ) as log:
        log.log_event(0, "INFO", "start")
        for k, messages in enumerate(steps):
            for topic, message in messages.items():
                log.log(topic, k, message)
            t_ns = k * DT_NS
            log.log("/tf", k, scene.frame_transform(t_ns, 0.0, 0.0, 0.0))
            if k == 0:
                log.log("/robot/scene", k, scene.static_scene(t_ns, A, B, ARM, STROKE, reference))
            log.log(
                "/robot/scene",
                k,
                scene.dynamic_scene(t_ns, [0.0] * 4, A, B, [1.0] * 4, MAX_FORCE, reference[k]),
            )
    written = time.perf_counter() - t0
    t0 = time.perf_counter()
    read_run(path)
    read = time.perf_counter() - t0
    with capsys.disabled():
        messages = sum(log.message_counts.values())
        print(
            f"\n[runlog cost] 3000 steps x all topics ({messages} msgs, "
            f"{path.stat().st_size / 1e6:.2f} MB): write {written:.3f} s, read_run {read:.3f} s"
        )
