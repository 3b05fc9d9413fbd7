"""Live view: `gpcbench run --live` and `gpcbench replay` serve every run.mcap topic over the Foxglove
WebSocket protocol, checked with the independent client (@foxglove/ws-protocol over `ws`)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
from mcap.reader import make_reader
from support.runlog import messages_without_timing

from gpcbench.errors import ConfigError, RunLogError
from gpcbench.log import TOPICS

ROOT = Path(__file__).resolve().parents[1]
JS = ROOT / "tests" / "js"
GOLDEN_RUN = ROOT / "tests" / "data" / "golden-run"
ENV = dict(os.environ, OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg")

pytest.importorskip("foxglove", reason="the Foxglove SDK (gpcbench[live]) is not installed")


def _node_missing() -> bool:
    return shutil.which("node") is None or not (JS / "node_modules" / "@foxglove" / "ws-protocol").is_dir()


def _file_counts(path: Path) -> Counter:
    with open(path, "rb") as handle:
        return Counter(channel.topic for _, channel, _ in make_reader(handle).iter_messages())


def _serve(args: list[str]) -> tuple[subprocess.Popen, str]:
    """Start a serving gpcbench command and return it with the ws:// address it printed."""
    proc = subprocess.Popen([sys.executable, "-m", "gpcbench.cli", *args, "--port", "0", "--wait-for-client"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV, cwd=ROOT)
    assert proc.stderr is not None
    for line in proc.stderr:
        if "ws://" in line:
            return proc, line.split()[-1]
    proc.kill()
    pytest.fail(f"no address printed: {proc.communicate()}")


def _client_command(url: str, expect: int, dump: str | None = None) -> list[str]:
    return ["node", str(JS / "live_client.mjs"), url, "--expect", str(expect), "--timeout", "60",
            *(["--dump", dump] if dump else [])]


def _client(url: str, expect: int, dump: str | None = None) -> dict:
    res = subprocess.run(_client_command(url, expect, dump), capture_output=True, text=True, timeout=90)
    return json.loads(res.stdout)


@pytest.mark.node
@pytest.mark.skipif(_node_missing(), reason="node or tests/js/node_modules missing (run `make js`)")
def test_replay_serves_every_message_of_the_file_with_its_schema() -> None:
    expected = _file_counts(GOLDEN_RUN / "run.mcap")
    proc, url = _serve(["replay", str(GOLDEN_RUN), "--speed", "0"])
    summary = _client(url, sum(expected.values()))
    _, stderr = proc.communicate(timeout=30)
    assert summary["ok"], summary["errors"]
    assert summary["channels"] == dict(expected)
    assert summary["schemas"] == {name: topic.schema_name for name, topic in TOPICS.items()}
    assert set(summary["encodings"].values()) == {"json"}
    assert proc.returncode == 0 and f"replayed {sum(expected.values())} messages" in stderr


@pytest.mark.node
@pytest.mark.skipif(_node_missing(), reason="node or tests/js/node_modules missing (run `make js`)")
def test_run_live_streams_what_it_writes(tmp_path: Path) -> None:
    common = ["-q", "--no-report", "--set", "simulation.duration=1.0", "--log-time", "sim"]
    proc, url = _serve(["run", "--live", "--speed", "0", "--out", str(tmp_path / "live"), *common])
    # 1 s at 20 ms: 50 samples on each per-sample topic, one more scene (the static part), 2 events
    expected = 50 * 9 + 1 + 2
    summary = _client(url, expected)
    stdout, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, stdout
    assert summary["ok"], summary["errors"]
    run_dir = next(p for p in (tmp_path / "live").iterdir() if not p.name.startswith("."))
    assert summary["channels"] == dict(_file_counts(run_dir / "run.mcap"))
    assert sum(summary["channels"].values()) == expected
    # the live log times are the file's: with --log-time sim, sample k at k * 20 ms
    assert summary["last_time_ns"]["/state"] == str(49 * 20_000_000)
    # The run.mcap written during the live run is the one written without: every message on every
    # topic at the same log time, equal but for what the controller's clock measured.
    res = subprocess.run([sys.executable, "-m", "gpcbench.cli", "run", "--out", str(tmp_path / "plain"), *common],
                         capture_output=True, text=True, env=ENV, cwd=ROOT, timeout=120)
    assert res.returncode == 0, res.stderr
    plain = next(p for p in (tmp_path / "plain").iterdir() if not p.name.startswith("."))
    assert messages_without_timing(run_dir / "run.mcap") == messages_without_timing(plain / "run.mcap")


@pytest.mark.node
@pytest.mark.skipif(_node_missing(), reason="node or tests/js/node_modules missing (run `make js`)")
def test_live_default_run_at_speed_4_delivers_the_file_in_order(tmp_path: Path) -> None:
    # The acceptance: the default experiment, --wait-for-client --speed 4.
    proc, url = _serve(["run", "--live", "--speed", "4", "-q", "--no-report", "--out", str(tmp_path)])
    summary = _client(url, 300 * 9 + 1 + 2, dump="/state")
    proc.communicate(timeout=60)
    assert proc.returncode == 0 and summary["ok"], summary["errors"]
    run_dir = next(p for p in tmp_path.iterdir() if not p.name.startswith("."))
    with open(run_dir / "run.mcap", "rb") as handle:
        written = [(m.log_time, json.loads(m.data)) for _, _, m in make_reader(handle).iter_messages(topics=["/state"])]
    got = [(int(t), msg) for t, msg in summary["dump"]]
    assert len(got) >= 0.9 * len(written) == 270
    assert [t for t, _ in got] == sorted(t for t, _ in got)
    assert all(msg == dict(written)[t] for t, msg in got)
    rtf = json.loads((run_dir / "metrics.json").read_text())["timing"]["realtime_factor"]
    assert rtf <= 4.0 * 1.05  # the pacing holds the loop to 4x; it can only be slower, not faster
    assert rtf >= 3.0  # the loop needs ~0.5 ms of the 5 ms a sample has at 4x


@pytest.mark.node
@pytest.mark.skipif(_node_missing(), reason="node or tests/js/node_modules missing (run `make js`)")
def test_replay_reaches_two_clients_at_once() -> None:
    from gpcbench.log.live import LiveServer, replay

    expected = sum(_file_counts(GOLDEN_RUN / "run.mcap").values())
    with LiveServer(port=0) as server:
        clients = [subprocess.Popen(_client_command(server.url, expected), stdout=subprocess.PIPE, text=True)
                   for _ in range(2)]
        # the replay starts once both have subscribed: each must receive the whole run, in order
        assert server.wait_for_client(clients=2)
        assert replay(GOLDEN_RUN, server, speed=0) == expected
        outs = [json.loads(c.communicate(timeout=90)[0]) for c in clients]
        assert server.wait_for_clients_to_leave()
    for out in outs:
        assert out["ok"], out["errors"]
        assert out["channels"] == dict(_file_counts(GOLDEN_RUN / "run.mcap"))


def test_replay_is_paced_to_the_log_times() -> None:
    # At speed 4 the golden run's 1 s of log time takes at least 0.25 s of wall time (a lower bound:
    # a loaded machine can only make it slower).
    from gpcbench.log.live import LiveServer, replay

    with LiveServer(port=0) as server:
        t0 = time.monotonic()
        sent = replay(GOLDEN_RUN, server, speed=4.0)
        elapsed = time.monotonic() - t0
    assert sent == sum(_file_counts(GOLDEN_RUN / "run.mcap").values())
    assert elapsed >= 0.98 * 0.98 / 4.0  # the last message is at 0.98 s


def test_replay_refuses_what_is_not_a_run(tmp_path: Path) -> None:
    from gpcbench.log.live import LiveServer, replay

    fifo = tmp_path / "run.mcap"
    os.mkfifo(fifo)
    with LiveServer(port=0) as server:
        with pytest.raises(RunLogError, match="is a FIFO"):
            replay(tmp_path, server)
        with pytest.raises(RunLogError, match="no such file"):
            replay(tmp_path / "missing", server)
        with pytest.raises(KeyError, match="not a run.mcap topic"):
            server.publish("/nope", 0, b"{}")


def test_a_port_in_use_is_one_line_exit_2() -> None:
    from gpcbench.log.live import LiveServer

    with LiveServer(port=0) as server:
        res = subprocess.run([sys.executable, "-m", "gpcbench.cli", "replay", str(GOLDEN_RUN), "--port",
                              str(server.port)], capture_output=True, text=True, env=ENV, timeout=60)
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0 and f"--port {server.port}" in res.stderr


def test_without_the_sdk_live_is_one_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    import builtins

    from gpcbench.log import live

    real_import = builtins.__import__

    def no_foxglove(name, *args, **kwargs):
        if name == "foxglove":
            raise ImportError("No module named 'foxglove'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_foxglove)
    with pytest.raises(ConfigError, match=r"pip install 'gpcbench\[live\]'"):
        live.LiveServer(port=0)


def test_replay_of_a_bad_path_is_one_line_before_any_server_starts(tmp_path: Path) -> None:
    fifo = tmp_path / "run.mcap"
    os.mkfifo(fifo)
    for target, problem in ((tmp_path / "missing", "no such file"), (tmp_path, "is a FIFO")):
        res = subprocess.run([sys.executable, "-m", "gpcbench.cli", "replay", str(target), "--port", "0"],
                             capture_output=True, text=True, env=ENV, timeout=60)
        assert res.returncode == 2 and problem in res.stderr
        assert res.stderr.strip().count("\n") == 0 and "ws://" not in res.stderr
