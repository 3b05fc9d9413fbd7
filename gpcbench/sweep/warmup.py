"""Warm-up imported by the forkserver before it forks sweep workers.

A fresh worker process spends about 0.25 s on its first variant importing the
numerics, MCAP and scipy submodules that :func:`gpcbench.experiment.run_experiment`
loads lazily. The local executor names this module in
``set_forkserver_preload``, so that work happens once in the server and every
worker forked from it starts warm. Importing it builds (but does not run) one
short experiment; nothing is written. Any failure is ignored: it only costs time.
"""

from __future__ import annotations


def warm_up() -> None:
    """Import what a run needs by building one short experiment."""
    try:
        import threadpoolctl  # noqa: F401

        import gpcbench.experiment  # noqa: F401
        import gpcbench.log.scene  # noqa: F401
        import gpcbench.log.writer  # noqa: F401
        from gpcbench.build import build_experiment
        from gpcbench.config import default_config

        build_experiment(
            default_config(["trajectory={type: point, duration: 0.2, hold: 0.2}", "simulation.steady_state_window=0.1"])
        )
    except Exception:  # noqa: BLE001 - a warm-up problem must never stop a sweep
        pass


warm_up()
