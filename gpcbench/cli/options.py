"""What the commands share: the ``--set`` option, loading a config, the stop flag for signals."""

from __future__ import annotations

import signal
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Annotated, Any

import typer

if TYPE_CHECKING:  # the config package imports the numerics: load it only when a command runs
    from gpcbench.config import ExperimentConfig

SetOption = Annotated[
    list[str] | None,
    typer.Option("--set", help="Override a config field: --set controller.prediction_horizon=20 (repeatable)."),
]


def load_experiment(config: Path | None, overrides: list[str] | None) -> ExperimentConfig:
    """Load ``config`` with ``--set`` overrides, or the built-in default when it is None."""
    from gpcbench.config import default_config, load_config

    if config is None:
        return default_config(overrides or [])
    return load_config(config, overrides or [])


class StopFlag:
    """SIGINT/SIGTERM set a flag the loop polls; a second signal aborts at once."""

    def __init__(self) -> None:
        self.requested = False
        self._old: dict[int, Any] = {}

    def __enter__(self) -> StopFlag:
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handler)
        return self

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)

    def __call__(self) -> bool:
        """Tell whether a stop was requested."""
        return self.requested
