"""Mutation score per module from a ``mutmut run`` (``make mutate``; README "Hardening").

``python -m support.mutation_score [--min PERCENT] MODULE.py...`` reads mutmut's results
(``mutants/<module>.py.meta``) and prints, per module, the mutants checked, killed (a test failed,
or the mutant timed out) and the names of the rest: survivors, mutants no selected test calls
("no tests") and suspicious ones. The score is killed / checked; a mutant mutmut has not checked
yet is listed and counts as not killed, so a partial run never reports a full score. Exit code 1
when a module scores under ``--min`` (default 95).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

#: mutmut's exit codes for a mutant (mutmut.stats.status_by_exit_code).
KILLED = {1, 3, 36, 37, -24, 24, 152, 255}
NAMES = {0: "survived", 5: "no tests", 33: "no tests", 34: "skipped", None: "not checked"}


def module_results(module: str, mutants: Path = Path("mutants")) -> dict[str, int | None]:
    """Exit code per mutant name of ``module`` (``gpcbench/safety.py``), from its ``.meta`` file."""
    meta = mutants / f"{module}.meta"
    if not meta.is_file():
        if (mutants / module).is_file():  # copied but nothing in it to mutate (imports only)
            return {}
        raise SystemExit(f"no mutmut results for {module} ({meta} is missing): run 'make mutate' first")
    return json.loads(meta.read_text(encoding="utf-8"))["exit_code_by_key"]


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("modules", nargs="+")
    parser.add_argument("--min", type=float, default=95.0, help="lowest acceptable score [%%]")
    parser.add_argument("--mutants", type=Path, default=Path("mutants"))
    args = parser.parse_args(argv)
    low = False
    print(f"{'module':34} {'mutants':>8} {'killed':>7} {'score':>7}")
    rest: list[str] = []
    for module in args.modules:
        codes = module_results(module, args.mutants)
        killed = sum(code in KILLED for code in codes.values())
        score = 100.0 * killed / len(codes) if codes else 100.0
        low |= score < args.min
        print(f"{module:34} {len(codes):8d} {killed:7d} {score:6.1f}%")
        rest += [f"  {NAMES.get(code, f'exit {code}')}: {name}" for name, code in sorted(codes.items())
                 if code not in KILLED]
    if rest:
        print("not killed (`mutmut show NAME` prints the change):")
        print("\n".join(rest))
    return 1 if low else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
