"""run.mcap: writer/reader round trips, the topic builders, the encoding and the logging cost."""

from __future__ import annotations

import json
import math
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.writer import Writer
from support.runlog import (
    ARM,
    CONFIG,
    DT,
    DT_NS,
    MAX_FORCE,
    METADATA,
    NUMERIC_TOPICS,
    STROKE,
    A,
    B,
    expected_columns,
    flipped,
    make_run_file,
    raw_messages,
    step_messages,
    validate,
)

from gpcbench.control.gpc import STAGES
from gpcbench.errors import RunLogError
from gpcbench.log import TOPICS, RunLogger, encode_message, read_run, scene, topics
from gpcbench.tools.check_mcap import check_mcap


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    return make_run_file(tmp_path_factory)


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
    assert seqs == [1, 2, 3, 4]  # the SDK writer numbers a channel's messages
    assert all(m.publish_time == m.log_time for _, _, m in raw_messages(tmp_path / "dt.mcap"))
    # A wall-clock start shifts every log time by the same integer.
    start = 1_765_000_000_123_456_789
    with RunLogger(tmp_path / "wall.mcap", sample_time=0.1, metadata={}, start_ns=start) as log:
        for k in (0, 1, 3):
            log.log("/tracking/error", k, {"t": k * 0.1})
    times = [m.log_time for _, _, m in raw_messages(tmp_path / "wall.mcap")]
    assert times == [start, start + 100_000_000, start + 300_000_000]
    assert read_run(tmp_path / "wall.mcap").metadata["gpcbench.run"]["log_time_start_ns"] == str(start)
    with pytest.raises(ValueError, match="start_ns"):
        RunLogger(tmp_path / "bad.mcap", sample_time=0.1, metadata={}, start_ns=-1)


def test_metadata_attachments_and_events(run_file):
    path, _ = run_file
    run = read_run(path)
    assert run.metadata == {"gpcbench.run": {"sample_time_ns": str(DT_NS), "log_time_start_ns": "0",
                                             "topics": ",".join(TOPICS), **METADATA}}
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
        with pytest.raises(ValueError, match="topic '/nope' is not a channel of this file"):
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
    assert topics.STATS_STAGES == STAGES and STAGES[:2] == ("kinematics", "observer")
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


# --- encoding ------------------------------------------------------------------------------

_leaf = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.text(max_size=5),
    st.floats(allow_nan=True, allow_infinity=True),
    st.just([]),
    st.just({}),
)
# min_size=1: the empty containers are leaves, so that `extend` builds nothing from nothing
# (hypothesis otherwise warns, now and then, that it does not recurse).
_tree = st.recursive(
    _leaf,
    lambda kids: (
        st.lists(kids, min_size=1, max_size=4)
        | st.dictionaries(st.text(max_size=4), kids, min_size=1, max_size=4)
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


def test_the_log_package_exports_its_names_lazily():
    import subprocess
    import sys

    import gpcbench.log as log

    assert sorted(log.__all__) == sorted(log._EXPORTS) and set(log.__all__) <= set(dir(log))
    assert all(getattr(log, name) is not None for name in log.__all__)
    # A light submodule does not load the MCAP library (nor the numerics through topics).
    code = "import sys, gpcbench.log.rundir; print('mcap' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full (Linux)")
def test_a_full_disk_is_an_oserror_at_the_next_write_not_a_warning_per_message():
    log = RunLogger("/dev/full", sample_time=DT, metadata={}, chunk_size=1024)
    with pytest.raises(OSError, match="cannot write"):
        for k in range(1000):
            log.log("/tracking/error", k, topics.tracking_error(0.0, [0.0] * 3, [0.0, 0.1, 0.0]))
    assert k < 10
    with pytest.raises(OSError, match="cannot finish"):
        log.close()
    log.close()  # idempotent
