"""Sweeps, runs and reports on object storage, against a real S3 API (moto's standalone server).

The server runs as a subprocess with authentication enforced (an IAM user with its own keys), behind
a TCP proxy the tests can cut to lose the connection mid-sweep. Dask workers run in another working
directory than the client, and never see the sweep directory.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from gpcbench.cli import app
from gpcbench.errors import ConfigError
from gpcbench.metrics import TIMING_KEYS
from gpcbench.storage import MARKER, StorageError, Store
from gpcbench.sweep import load_sweep, merge_sweeps, run_sweep

s3fs = pytest.importorskip("s3fs")
MOTO = Path(sys.executable).with_name("moto_server")
needs_moto = pytest.mark.skipif(not MOTO.exists(), reason="moto[server] is not installed")

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Proxy:
    """A TCP forwarder to the S3 server; :meth:`cut` drops every connection and refuses new ones."""

    def __init__(self, target: int) -> None:
        self.target, self.port = target, _free_port()
        self.conns: list[socket.socket] = []
        self.listener: socket.socket | None = None
        self.restore()

    def restore(self) -> None:
        self.listener = socket.create_server(("127.0.0.1", self.port), reuse_port=False)
        threading.Thread(target=self._accept, args=(self.listener,), daemon=True).start()

    def cut(self) -> None:
        assert self.listener is not None
        self.listener.close()
        for c in self.conns:
            with contextlib.suppress(OSError):
                c.shutdown(socket.SHUT_RDWR)
        self.conns.clear()

    def _accept(self, listener: socket.socket) -> None:
        while True:
            try:
                client, _ = listener.accept()
            except OSError:
                return
            upstream = socket.create_connection(("127.0.0.1", self.target))
            self.conns += [client, upstream]
            for a, b in ((client, upstream), (upstream, client)):
                threading.Thread(target=self._pipe, args=(a, b), daemon=True).start()

    @staticmethod
    def _pipe(a: socket.socket, b: socket.socket) -> None:
        try:
            while data := a.recv(65536):
                b.sendall(data)
        except OSError:
            pass
        finally:
            for s in (a, b):
                with contextlib.suppress(OSError):
                    s.shutdown(socket.SHUT_RDWR)
            a.close()


def test_complete_or_absent_on_an_object_store(tmp_path: Path) -> None:
    # fsspec's in-memory file system behaves as object storage here: no rename, a marker per directory.
    from gpcbench.sweep.summary import read_variant

    store = Store("memory://gpcbench-test/sweep")
    files = {"meta.json": b'{"config_sha256": "abc"}', "metrics.json": b'{"status": "completed"}'}
    store.publish("runs/v", files)
    assert store.complete("runs/v") and read_variant(store, "abc", "runs/v") == {"status": "completed"}
    assert read_variant(store, "other", "runs/v") is None
    with pytest.raises(FileExistsError):
        store.publish("runs/v", files)
    # a directory whose marker never came (a kill between copy and marker) is absent
    store.write_bytes("runs/w/meta.json", files["meta.json"])
    store.write_bytes("runs/w/metrics.json", files["metrics.json"])
    assert not store.complete("runs/w") and read_variant(store, "abc", "runs/w") is None
    store.publish("runs/w", {**files, "run.mcap": b"x"}, replace=True)
    assert store.complete("runs/w") and store.listdir("runs") == ["v", "w"]  # no staging left
    assert store.read_bytes("runs/w/run.mcap", 10) == b"x"
    got = store.download("runs/w", tmp_path / "w")
    assert sorted(p.name for p in got.iterdir()) == ["meta.json", "metrics.json", "run.mcap"]
    with pytest.raises(ValueError, match="no such"):
        store.download("runs/x", tmp_path / "x")
    store.remove("")


@pytest.fixture(scope="module")
def s3() -> Iterator[dict[str, str]]:
    """An S3 server with a bucket ``gpcb`` and an IAM user's keys; yields the client environment."""
    import boto3

    port = _free_port()
    # The first requests (creating the user, its keys, the bucket) need no signature; then every
    # request must be signed with a key the server knows.
    env = dict(os.environ, INITIAL_NO_AUTH_ACTION_COUNT="4")
    server = subprocess.Popen([str(MOTO), "-H", "127.0.0.1", "-p", str(port)], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(200):
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/moto-api/", timeout=1)
                break
            except OSError:
                time.sleep(0.05)
        url = f"http://127.0.0.1:{port}"
        anon = {"endpoint_url": url, "region_name": "us-east-1", "aws_access_key_id": "x", "aws_secret_access_key": "y"}
        iam = boto3.client("iam", **anon)
        iam.create_user(UserName="gpcbench")
        policy = {"Version": "2012-10-17", "Statement": [{"Effect": "Allow", "Action": "*", "Resource": "*"}]}
        iam.put_user_policy(UserName="gpcbench", PolicyName="all", PolicyDocument=json.dumps(policy))
        key = iam.create_access_key(UserName="gpcbench")["AccessKey"]
        boto3.client("s3", **{**anon, "aws_access_key_id": key["AccessKeyId"],
                              "aws_secret_access_key": key["SecretAccessKey"]}).create_bucket(Bucket="gpcb")
        proxy = Proxy(port)
        yield {"AWS_ACCESS_KEY_ID": key["AccessKeyId"], "AWS_SECRET_ACCESS_KEY": key["SecretAccessKey"],
               "AWS_DEFAULT_REGION": "us-east-1", "AWS_ENDPOINT_URL": f"http://127.0.0.1:{proxy.port}",
               "AWS_MAX_ATTEMPTS": "2", "proxy": proxy}  # type: ignore[misc]
    finally:
        server.terminate()
        server.wait()
        with contextlib.suppress(NameError, AssertionError):
            proxy.cut()


@pytest.fixture
def aws(s3, monkeypatch) -> dict[str, str]:
    for k, v in s3.items():
        if k != "proxy":
            monkeypatch.setenv(k, v)
    for k in ("AWS_PROFILE", "AWS_SESSION_TOKEN"):
        monkeypatch.delenv(k, raising=False)
    return s3


def _sweep(tmp_path: Path, values: list[int], hold: float = 0.2) -> Path:
    data = {"name": "cloud", "base": str(ROOT / "configs/paper/psd.yaml"),
            "set": {"trajectory": {"type": "point", "duration": 0.2, "hold": hold},
                    "simulation.steady_state_window": 0.1},
            "grid": {"controller.gain": values}, "gates": ["tracking.position_max_mm < 100"]}
    path = tmp_path / "cloud.yaml"
    path.write_text(yaml.safe_dump(data), "utf-8")
    return path


def _objects(prefix: str) -> list[str]:
    return sorted(s3fs.S3FileSystem(skip_instance_cache=True).find(prefix))


def _summary(text: str) -> list[dict[str, str]]:
    rows = list(csv.DictReader(io.StringIO(text)))
    return [{k: v for k, v in r.items() if k not in TIMING_KEYS} for r in rows]


@needs_moto
@pytest.mark.slow  # ~15 s: two sweeps on a LocalCluster, a report and two merges
def test_dask_sweep_into_s3_matches_a_local_one_then_report_and_merge(aws, tmp_path: Path, monkeypatch) -> None:
    from distributed import Client, LocalCluster

    path = _sweep(tmp_path, [4000, 5000, 6000])
    elsewhere = tmp_path / "worker-cwd"
    elsewhere.mkdir()
    client_cwd = tmp_path / "client-cwd"
    client_cwd.mkdir()
    monkeypatch.chdir(client_cwd)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        client.run(os.chdir, str(elsewhere))  # the workers' working directory is not the client's
        assert set(client.run(os.getcwd).values()) == {str(elsewhere)}
        cloud = run_sweep(load_sweep(path), "s3://gpcb/sweeps/a", executor="dask", scheduler=cluster.scheduler_address)
        # a relative local --out: a worker writing to it would write under its own cwd
        local = run_sweep(load_sweep(path), "local-out", executor="dask", scheduler=cluster.scheduler_address)
    assert cloud.exit_code == 0 and local.exit_code == 0
    assert list(elsewhere.iterdir()) == [] and (client_cwd / "local-out" / "summary.csv").is_file()
    fs = s3fs.S3FileSystem(skip_instance_cache=True)
    assert _summary(fs.cat_file("gpcb/sweeps/a/summary.csv").decode()) == _summary(
        (client_cwd / "local-out" / "summary.csv").read_text())
    names = [r["name"] for r in cloud.rows]
    assert _objects(f"gpcb/sweeps/a/runs/{names[0]}") == [
        f"gpcb/sweeps/a/runs/{names[0]}/{f}" for f in (MARKER, "config.yaml", "meta.json", "metrics.json", "run.mcap")]
    assert not any("/.staging" in k or k.endswith(".sweep.lock") for k in _objects("gpcb/sweeps/a"))

    res = runner.invoke(app, ["report", f"s3://gpcb/sweeps/a/runs/{names[0]}"])
    assert res.exit_code == 0, res.output
    figures = _objects(f"gpcb/sweeps/a/runs/{names[0]}/figures")
    assert {"overview.png", "report.md", "metrics.csv", MARKER} <= {k.rsplit("/", 1)[1] for k in figures}
    assert fs.cat_file(f"gpcb/sweeps/a/runs/{names[0]}/figures/overview.png").startswith(b"\x89PNG")

    merged = merge_sweeps(["s3://gpcb/sweeps/a"], "s3://gpcb/sweeps/merged")
    into_local = merge_sweeps(["s3://gpcb/sweeps/a"], tmp_path / "merged")
    assert merged.exit_code == 0 and into_local.exit_code == 0
    assert _summary(fs.cat_file("gpcb/sweeps/merged/summary.csv").decode()) == _summary(
        (tmp_path / "merged" / "summary.csv").read_text())
    assert (tmp_path / "merged" / "runs" / names[2] / "run.mcap").is_file()


@needs_moto
def test_bad_bucket_credentials_and_lost_connection(aws, tmp_path: Path, monkeypatch) -> None:
    path = _sweep(tmp_path, [4000, 5000, 6000])

    def one_line(args: list[str], code: int) -> str:
        res = runner.invoke(app, args)
        lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
        assert res.exit_code == code and len(lines) == 1 and "Traceback" not in res.output, res.output
        return lines[0]

    assert "bucket does not exist" in one_line(["sweep", str(path), "--out", "s3://no-such-bucket/x", "-q"], 2)
    assert "bucket does not exist" in one_line(["run", "--out", "s3://no-such-bucket/x", "-q"], 2)
    monkeypatch.setenv("AWS_ACCESS_KEY_ID", "AKIAWRONGWRONGWRONG0")
    assert "access denied" in one_line(["sweep", str(path), "--out", "s3://gpcb/x", "-q"], 2)
    assert "access denied" in one_line(["report", "s3://gpcb/x/runs/000"], 2)
    monkeypatch.setenv("AWS_ACCESS_KEY_ID", aws["AWS_ACCESS_KEY_ID"])

    # The connection is lost after the first variant is published: exit 1, one line; --resume ends it.
    proxy = aws["proxy"]
    publish = Store.publish
    calls = []

    def publish_then_cut(self, *args, **kwargs):
        if calls:
            proxy.cut()
        calls.append(1)
        return publish(self, *args, **kwargs)

    monkeypatch.setattr(Store, "publish", publish_then_cut)
    args = ["sweep", str(path), "--out", "s3://gpcb/lost", "--workers", "1", "-q"]
    try:
        assert "storage unreachable" in one_line(args, 1)
    finally:
        proxy.restore()
    monkeypatch.setattr(Store, "publish", publish)
    done = [k.split("/")[3] for k in _objects("gpcb/lost/runs") if k.endswith(MARKER)]
    assert len(done) == 1
    # the lock could not be removed either: it stays in the bucket, and --resume takes it over
    assert "gpcb/lost/.sweep.lock" in _objects("gpcb/lost")
    res = run_sweep(load_sweep(path), "s3://gpcb/lost", workers=1, resume=True)
    assert res.skipped == [int(done[0][:3])] and sorted(res.ran + res.skipped) == [0, 1, 2]
    assert res.exit_code == 0 and "gpcb/lost/.sweep.lock" not in _objects("gpcb/lost")
    with pytest.raises(StorageError):
        proxy.cut()
        try:
            Store("s3://gpcb/lost").read_bytes("summary.csv", 10**6)
        finally:
            proxy.restore()
    with pytest.raises(ConfigError, match="already holds sweep results"):
        run_sweep(load_sweep(path), "s3://gpcb/lost", workers=1)


@needs_moto
def test_killed_client_resumes_exactly_the_missing_variants_in_the_bucket(aws, tmp_path: Path) -> None:
    path = _sweep(tmp_path, [3000, 4000, 5000, 6000, 7000, 8000], hold=3.0)
    env = {**os.environ, **{k: v for k, v in aws.items() if k != "proxy"}, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "gpcbench.cli", "sweep", str(path), "--out", "s3://gpcb/killed", "--workers", "1",
           "-q"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                            env=env)
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and proc.poll() is None:
            if sum(k.endswith(MARKER) for k in _objects("gpcb/killed/runs")) >= 2:
                break
            time.sleep(0.1)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the client, its worker server and workers
        proc.wait()
    done = sorted(k.split("/")[3] for k in _objects("gpcb/killed/runs") if k.endswith(MARKER))
    assert 2 <= len(done) < 6 and "gpcb/killed/.sweep.lock" in _objects("gpcb/killed")

    res = run_sweep(load_sweep(path), "s3://gpcb/killed", workers=2, resume=True)
    assert sorted(res.skipped) == [int(name[:3]) for name in done]
    assert sorted(res.ran) == sorted(set(range(6)) - set(res.skipped))
    assert res.exit_code == 0 and "gpcb/killed/.sweep.lock" not in _objects("gpcb/killed")
    shutil.rmtree(tmp_path, ignore_errors=True)
