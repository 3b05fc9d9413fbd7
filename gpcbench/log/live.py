"""Serve a run over the Foxglove WebSocket protocol, live or replayed from its run.mcap.

:class:`LiveServer` starts the official Foxglove SDK's server (``foxglove.start_server``) on its own
SDK context and advertises one channel per topic of :data:`gpcbench.log.TOPICS`, with the same
schema names and JSON Schemas as run.mcap: one message layout for the file and the wire.
:func:`replay` serves a finished run.mcap through it, paced to its log times.

The SDK is an optional dependency (``pip install 'gpcbench[live]'``); without it
:class:`LiveServer` raises :class:`~gpcbench.errors.ConfigError` with that hint.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import Any

from gpcbench._files import MAX_MCAP_BYTES, open_regular
from gpcbench.errors import ConfigError, RunLogError
from gpcbench.log.topics import TOPICS

__all__ = ["LiveServer", "Pacer", "replay"]

#: Per-client buffer of outgoing messages: a whole replayed run at full speed fits, so a client
#: that is momentarily slower than the replay loses nothing (the SDK drops the oldest beyond it).
MESSAGE_BACKLOG = 1 << 16
#: After the first subscription, the start waits until no new one has come for this long [s]: a
#: viewer subscribes to the channels of all its panels in one burst.
SUBSCRIPTION_QUIET_S = 0.25
#: Connection hint printed with the address.
FOXGLOVE_HINT = "Foxglove: Open connection > Foxglove WebSocket > {url}"


def _sdk() -> Any:
    try:
        import foxglove
    except ImportError:
        raise ConfigError("--live needs the Foxglove SDK: pip install 'gpcbench[live]' (or make install)") from None
    return foxglove


class Pacer:
    """Hold a stream to wall-clock time: the item at stream time t is due ``t / speed`` after the first.

    The one pacing of both live paths: the closed loop of ``gpcbench run --live`` (t = k·dt) and
    :func:`replay` (t = the message's log time).

    Parameters
    ----------
    speed : float > 0
        Stream seconds per wall-clock second.

    Examples
    --------
    >>> pacer = Pacer(speed=100.0)
    >>> pacer.wait(0.0), pacer.wait(0.5)   # the second is due 5 ms after the first
    (True, True)
    """

    #: Longest sleep between two polls of ``should_stop`` [s], so a signal is acted on promptly.
    POLL_S = 0.05

    def __init__(self, speed: float) -> None:
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed!r}")
        self.speed = float(speed)
        self._origin: float | None = None

    def wait(self, t_s: float, should_stop: Callable[[], bool] | None = None) -> bool:
        """Sleep until stream time `t_s` [s] is due; False if `should_stop` said so first."""
        now = time.monotonic()
        if self._origin is None:
            self._origin = now - t_s / self.speed
        due = self._origin + t_s / self.speed
        while (delay := due - time.monotonic()) > 0:
            if should_stop is not None and should_stop():
                return False
            time.sleep(min(delay, self.POLL_S))
        return True


class LiveServer:
    """A Foxglove WebSocket server with one channel per run.mcap topic.

    Parameters
    ----------
    host : str, optional
        Address to bind (default loopback, ``127.0.0.1``).
    port : int, optional
        TCP port (default 8765; 0 picks a free one, see :attr:`port`).
    name : str, optional
        Server name shown by the viewer.

    Raises
    ------
    ConfigError
        Without the SDK, or when the port cannot be bound.

    Examples
    --------
    >>> with LiveServer(port=0) as server:     # port 0: any free port
    ...     server.publish("/tracking/error", 0, {"t": 0.0, "ex": 0.0, "ez": 0.0, "epsi": 0.0,
    ...                                              "position": 0.0, "rotation": 0.0})
    ...     server.url.startswith("ws://127.0.0.1:")
    True
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 8765, name: str = "gpcbench") -> None:
        foxglove = _sdk()
        self.host = host
        self._listener = _Listener()
        self._context = foxglove.Context()
        self._channels = {
            topic.name: foxglove.Channel(
                topic.name,
                schema=foxglove.Schema(name=topic.schema_name, encoding="jsonschema", data=topic.schema_data),
                message_encoding="json",
                context=self._context,
            )
            for topic in TOPICS.values()
        }
        try:
            self._server = foxglove.start_server(name=name, host=host, port=port, context=self._context,
                                                 server_listener=self._listener,
                                                 message_backlog_size=MESSAGE_BACKLOG)
        except Exception as exc:  # the SDK reports a bind failure as a plain RuntimeError
            raise ConfigError(f"--port {port}: cannot serve on {host}:{port} ({exc})") from None
        self.port = int(self._server.port)

    @property
    def url(self) -> str:
        """The ``ws://host:port`` address a viewer connects to."""
        return f"ws://{self.host}:{self.port}"

    @property
    def hint(self) -> str:
        """One line telling a user how to connect Foxglove."""
        return FOXGLOVE_HINT.format(url=self.url)

    def publish(self, topic: str, log_time_ns: int, message: dict[str, Any] | bytes) -> None:
        """Send one message on `topic` (a dict, or JSON already encoded) at `log_time_ns` [ns]."""
        channel = self._channels.get(topic)
        if channel is None:
            raise KeyError(f"{topic}: not a run.mcap topic ({', '.join(self._channels)})")
        channel.log(message, log_time=int(log_time_ns))

    def wait_for_client(self, should_stop: Callable[[], bool] | None = None, poll_s: float = 0.05,
                        clients: int = 1) -> bool:
        """Block until `clients` clients have subscribed and their burst of subscriptions has settled.

        Returns False if `should_stop` said so first.
        """
        while self._listener.clients < clients:
            if should_stop is not None and should_stop():
                return False
            self._listener.first.wait(poll_s)
        while time.monotonic() - self._listener.last_change < SUBSCRIPTION_QUIET_S:
            if should_stop is not None and should_stop():
                return False
            time.sleep(poll_s / 5)
        return True

    def wait_for_clients_to_leave(self, should_stop: Callable[[], bool] | None = None, poll_s: float = 0.05) -> bool:
        """Block while any client is subscribed (its queued messages are still being sent).

        Returns False if `should_stop` said so first.
        """
        while self._listener.active:
            if should_stop is not None and should_stop():
                return False
            time.sleep(poll_s)
        return True

    def close(self) -> None:
        """Stop the server (clients are disconnected)."""
        self._server.stop()

    def __enter__(self) -> LiveServer:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 trace: TracebackType | None) -> None:
        self.close()


class _Listener:
    """SDK server listener: which (client, channel) subscriptions are open, and since when."""

    def __init__(self) -> None:
        self.first = threading.Event()
        self.last_change = time.monotonic()
        self._open: set[tuple[int, int]] = set()
        self._lock = threading.Lock()

    @property
    def active(self) -> bool:
        """True while at least one client is subscribed to a channel."""
        with self._lock:
            return bool(self._open)

    @property
    def clients(self) -> int:
        """Number of clients subscribed to at least one channel."""
        with self._lock:
            return len({client for client, _ in self._open})

    def on_subscribe(self, client: Any, channel: Any) -> None:
        with self._lock:
            self._open.add((client.id, channel.id))
            self.last_change = time.monotonic()
        self.first.set()

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        with self._lock:
            self._open.discard((client.id, channel.id))
            self.last_change = time.monotonic()


def replay(path: str | Path, server: LiveServer, speed: float = 1.0,
           should_stop: Callable[[], bool] | None = None) -> int:
    """Serve every message of a run.mcap in log-time order, paced to ``log time / speed``.

    Parameters
    ----------
    path : str or Path
        A run directory or its run.mcap (a plan directory's plan.mcap too).
    server : LiveServer
        Where to publish.
    speed : float >= 0, optional
        Playback speed: 1 real time, 2 twice as fast, 0 as fast as possible.
    should_stop : callable, optional
        Polled between messages; True ends the replay early.

    Returns
    -------
    int
        Messages sent.

    Raises
    ------
    RunLogError
        When the file is not a readable MCAP.
    """
    from mcap.reader import make_reader

    from gpcbench.log.reader import run_file

    if not speed >= 0:
        raise ValueError(f"speed must be >= 0, got {speed!r}")
    mcap_path = run_file(Path(path))
    # the one bounded reader: refuses a FIFO, a device or a directory in one line
    handle, _ = open_regular(mcap_path, MAX_MCAP_BYTES, "MCAP", RunLogError)
    sent = 0
    pacer = Pacer(speed) if speed > 0 else None
    try:
        with handle:
            for _, channel, message in make_reader(handle).iter_messages(log_time_order=True):
                if channel.topic not in TOPICS:
                    continue
                if pacer is not None and not pacer.wait(message.log_time * 1e-9, should_stop):
                    return sent
                if should_stop is not None and should_stop():
                    return sent
                server.publish(channel.topic, message.log_time, message.data)
                sent += 1
    except (OSError, ValueError, EOFError) as exc:
        raise RunLogError(f"{mcap_path}: cannot replay ({exc})") from None
    return sent
