"""run.mcap checkers: gpcbench.tools.check_mcap and the independent TypeScript reader."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from support.runlog import (
    DT,
    JS_DIR,
    flipped,
    make_run_file,
)

from gpcbench.errors import RunLogError
from gpcbench.log import TOPICS, RunLogger, read_run
from gpcbench.tools.check_mcap import check_mcap, main


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    return make_run_file(tmp_path_factory)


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
    assert check_mcap(tmp_path / "missing.mcap") == [f"cannot read file: {tmp_path / 'missing.mcap'}: no such file"]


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
