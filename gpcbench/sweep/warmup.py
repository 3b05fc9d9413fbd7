"""Warm-up imported by the forkserver before it forks sweep workers.

A fresh worker process spends about 0.25 s on its first variant importing the
numerics, MCAP and scipy submodules that :func:`gpcbench.experiment.run_experiment`
loads lazily. The local executor names this module in
``set_forkserver_preload``, so that work happens once in the server and every
worker forked from it starts warm. Importing it builds (but does not run) one
short experiment; nothing is written.

It also imports the sweep process's main script (named in :data:`MAIN_ENV`) once, as
multiprocessing's ``"__main__"`` preload means to (on Python 3.11 the forkserver never receives
the script's path, so that preload does nothing): a worker forked from a server that has the
script as its ``__main__`` skips the import, which otherwise each worker does when it starts (a
script importing ``distributed`` costs each worker 0.3-0.6 s of a 2-3 s sweep). Any failure is
ignored: it only costs time (the workers then import the script themselves, as without it).
"""

from __future__ import annotations

import contextlib
import os
import sys

from gpcbench.sweep.lifeline import MAIN_ENV

__all__ = ["import_main", "warm_up"]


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


def import_main() -> None:
    """Import the script named in :data:`MAIN_ENV` as ``__main__``, the way a spawned worker would.

    While it runs, this process counts as bootstrapping (multiprocessing's ``_inheriting``), so a
    script that starts processes without an ``if __name__ == "__main__"`` guard raises here
    instead of starting them. Nothing happens when the variable is unset.
    """
    path = os.environ.get(MAIN_ENV)
    if not path:
        return
    from multiprocessing import process, spawn

    current = process.current_process()
    current._inheriting = True  # type: ignore[attr-defined]
    sys.path.insert(0, os.path.dirname(path))  # as when the script runs: its folder first
    try:
        spawn.import_main_path(path)
    except BaseException:  # noqa: BLE001, S110 - even SystemExit: the workers then import it themselves
        pass
    finally:
        del current._inheriting  # type: ignore[attr-defined]
        with contextlib.suppress(ValueError):
            sys.path.remove(os.path.dirname(path))


warm_up()
import_main()
