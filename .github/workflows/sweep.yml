# Regression gate: the shipped sweep split over 4 matrix jobs, merged and gated in one job.
#
# Each shard job runs `gpcbench sweep --shard i/4` (the variants with index % 4 == i - 1) and
# uploads its sweep directory, also when its own gates fail (exit 1), so the merge job always
# sees every shard. The merge job combines them with `gpcbench sweep merge`, publishes the gate
# report as the job summary and fails when any gate fails or any variant did not complete.
name: sweep

on:
  pull_request:
    paths: ["gpcbench/**", "configs/**", "pyproject.toml", ".github/workflows/sweep.yml"]
  push:
    branches: [main]
  workflow_dispatch:

env:
  SWEEP: configs/sweeps/paper-horizons.yaml
  OPENBLAS_NUM_THREADS: "1"
  MPLBACKEND: Agg

jobs:
  shard:
    runs-on: ubuntu-latest
    strategy:
      fail-fast: false
      matrix:
        shard: [1, 2, 3, 4]
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
          cache: pip
      - run: make install
      - name: Validate the sweep (every variant, before anything runs)
        run: .venv/bin/gpcbench sweep "$SWEEP" --dry-run --shard ${{ matrix.shard }}/4
      - name: Run shard ${{ matrix.shard }}/4
        run: .venv/bin/gpcbench sweep "$SWEEP" --shard ${{ matrix.shard }}/4 --out sweep-shard-${{ matrix.shard }} --quiet
      - name: Upload the shard
        if: ${{ !cancelled() }}
        uses: actions/upload-artifact@v4
        with:
          name: sweep-shard-${{ matrix.shard }}
          path: sweep-shard-${{ matrix.shard }}/
          if-no-files-found: error
          retention-days: 14

  merge:
    needs: shard
    if: ${{ !cancelled() }}
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
          cache: pip
      - run: make install
      - uses: actions/download-artifact@v4
        with:
          pattern: sweep-shard-*
          path: shards
      - name: Merge the shards and check the gates
        run: .venv/bin/gpcbench sweep merge shards/sweep-shard-* --out sweep-merged
      - name: Gate report
        if: ${{ !cancelled() }}
        run: test -f sweep-merged/gates.md && cat sweep-merged/gates.md >> "$GITHUB_STEP_SUMMARY"
      - name: Upload the merged sweep (summary, figures, gates)
        if: ${{ !cancelled() }}
        uses: actions/upload-artifact@v4
        with:
          name: sweep-merged
          path: |
            sweep-merged/summary.csv
            sweep-merged/summary.json
            sweep-merged/gates.json
            sweep-merged/gates.md
            sweep-merged/sweep.json
            sweep-merged/figures/
