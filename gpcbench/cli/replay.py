"""``gpcbench replay``: serve a finished run.mcap over the Foxglove WebSocket protocol."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from gpcbench.cli.options import StopFlag

HostOption = Annotated[str, typer.Option("--host", help="Address to bind (loopback by default).")]
PortOption = Annotated[int, typer.Option("--port", min=0, max=65535, help="TCP port (0: any free one).")]
SpeedOption = Annotated[float, typer.Option("--speed", min=0.0, help="Playback speed: 1 real time, 0 fastest.")]
WaitOption = Annotated[bool, typer.Option("--wait-for-client", help="Start only when a viewer has subscribed.")]


def replay(
    run_dir: Annotated[Path, typer.Argument(help="Run directory (or its run.mcap) to serve.")],
    host: HostOption = "127.0.0.1",
    port: PortOption = 8765,
    speed: SpeedOption = 1.0,
    wait_for_client: WaitOption = False,
) -> None:
    """Serve a finished run live to Foxglove, paced to its log times."""
    from gpcbench._files import MAX_MCAP_BYTES, open_regular
    from gpcbench.errors import RunLogError
    from gpcbench.log.live import LiveServer
    from gpcbench.log.live import replay as serve
    from gpcbench.log.reader import run_file

    path = run_file(run_dir)
    # Refuse a missing or special file before a server is started and its address printed.
    handle, _ = open_regular(path, MAX_MCAP_BYTES, "MCAP", RunLogError)
    handle.close()
    with StopFlag() as stop, LiveServer(host, port) as server:
        typer.echo(f"serving {path} on {server.url}", err=True)
        typer.echo(server.hint, err=True)
        if wait_for_client and not server.wait_for_client(stop):
            raise typer.Exit(1)
        sent = serve(path, server, speed, should_stop=stop)
        if not stop():
            typer.echo(f"replayed {sent} messages; serving until the viewer disconnects (Ctrl-C ends)", err=True)
            server.wait_for_clients_to_leave(stop)
    typer.echo(f"replayed {sent} messages" + (" (interrupted)" if stop() else ""), err=True)
    if stop():
        raise typer.Exit(1)
