"""Child process of tests/test_resource_bounds.py: one gpcbench command over many inputs, each timed.

``python -m support.bounded RESULTS SECONDS COMMAND [ARGS...] -- INPUT...`` runs
``gpcbench COMMAND INPUT ARGS...`` in this process for every input, one after the other, and writes
one JSON line per input to RESULTS: the input, the exit code, the wall time [s] and this process's
peak resident set so far [KiB] (``ru_maxrss``, which never decreases). Before each input it writes
a ``start`` line and arms ``SIGALRM`` for SECONDS with its default action, so an input that runs
longer kills the process and the last ``start`` line names it. The parent measures the child's
peak RSS from outside (``os.wait4``), so a child that dies still has a measured peak.
"""

from __future__ import annotations

import json
import resource
import signal
import sys
import time


def main(argv: list[str]) -> None:
    results, seconds, command, *rest = argv
    split = rest.index("--")
    args, inputs = rest[:split], rest[split + 1:]
    from gpcbench.cli.app import app

    signal.signal(signal.SIGALRM, signal.SIG_DFL)
    with open(results, "a", encoding="utf-8") as out:
        for path in inputs:
            out.write(json.dumps({"start": path}) + "\n")
            out.flush()
            signal.alarm(int(seconds))
            began = time.perf_counter()
            try:
                app([command, path, *args], prog_name="gpcbench")
                code: int | str = 0
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else 1
            except BaseException as exc:  # noqa: BLE001 - a traceback is what the parent reports
                code = f"{type(exc).__name__}: {exc}"[:300]
            elapsed = time.perf_counter() - began
            signal.alarm(0)
            peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
            out.write(json.dumps({"input": path, "exit": code, "seconds": elapsed, "peak_kib": peak}) + "\n")
            out.flush()


if __name__ == "__main__":
    main(sys.argv[1:])
