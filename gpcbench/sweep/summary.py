"""Sweep outputs: summary rows, summary.csv/json, the gate report, and merging shards.

A sweep directory holds::

    sweep.json       the expanded sweep (variants, overrides, config hashes, gates)
    runs/<variant>/  one complete run directory per variant (config.yaml, meta.json, run.mcap,
                     metrics.json)
    summary.csv      one row per variant: index, name, overrides, each swept field, status,
    summary.json     stop_reason, run_dir (relative to the sweep folder), controller, every metric
    gates.json       per gate: variants checked, passed, failed, worst value
    gates.md         the same as a Markdown table (for CI job summaries)
    figures/         each gated metric against each swept field (PNG)
"""

from __future__ import annotations

import csv
import json
import math
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gpcbench._files import MAX_JSON_BYTES, read_text_bounded, replacing
from gpcbench._text import markdown_cell, printable
from gpcbench.errors import ConfigError
from gpcbench.log.rundir import write_json
from gpcbench.metrics import METRIC_KEYS, TIMING_KEYS
from gpcbench.storage import Store
from gpcbench.sweep.gates import evaluate_gates, parse_condition
from gpcbench.sweep.names import VARIANT_NAME, format_value

MANIFEST = "sweep.json"
RUNS = "runs"
ROW_COLUMNS = ("index", "name", "overrides", "status", "stop_reason", "run_dir", "controller")


@dataclass
class SweepResult:
    """What :func:`~gpcbench.sweep.run_sweep` and :func:`merge_sweeps` return."""

    out: Path | str
    """The sweep directory (a URL on object storage)."""
    rows: list[dict[str, Any]]
    gates: list[dict[str, Any]]
    figures: list[Any] = field(default_factory=list)
    wall_time_s: float = 0.0
    ran: list[int] = field(default_factory=list)
    skipped: list[int] = field(default_factory=list)
    task_time_s: list[float] = field(default_factory=list)
    """Wall time of each variant that ran, measured on its worker [s] (scheduler overhead: the rest)."""
    client_cpu_s: float = 0.0
    """CPU time of the sweep process (all its threads) while the variants ran [s]: receiving their
    results and writing their run directories (the summary and figures after them excluded)."""

    @property
    def failed_rows(self) -> list[dict[str, Any]]:
        """Rows of variants that did not complete."""
        return [r for r in self.rows if r["status"] != "completed"]

    @property
    def gates_passed(self) -> bool:
        """True if no gate failed."""
        return all(g["status"] != "fail" for g in self.gates)

    @property
    def exit_code(self) -> int:
        """0 when every gate passed and every variant completed, else 1."""
        return 0 if self.gates_passed and not self.failed_rows else 1


def flatten_metrics(metrics: dict[str, Any] | None) -> dict[str, Any]:
    """Every key of :data:`~gpcbench.metrics.METRIC_KEYS` from metrics.json (None if absent)."""
    out: dict[str, Any] = {}
    for key in METRIC_KEYS:
        node: Any = metrics or {}
        for part in key.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        out[key] = node
    return out


def make_row(
    variant: dict[str, Any],
    fields: list[str],
    metrics: dict[str, Any] | None,
    *,
    status: str | None = None,
    stop_reason: str | None = None,
    run_dir: str | None = None,
) -> dict[str, Any]:
    """One summary row from a manifest variant entry and its metrics.json (or a failure)."""
    m = metrics or {}
    row: dict[str, Any] = {
        "index": variant["index"],
        "name": variant["name"],
        "overrides": variant["overrides"],
        "status": status or m.get("status", "failed"),
        "stop_reason": stop_reason if stop_reason is not None else m.get("stop_reason"),
        "run_dir": run_dir,
        "controller": m.get("controller"),
    }
    for f in fields:
        row[f] = variant["overrides"].get(f)
    row.update(flatten_metrics(metrics))
    return row


def comparable(row: dict[str, Any]) -> dict[str, Any]:
    """Return a row without its timing metrics and run directory (machine-dependent parts)."""
    return {k: v for k, v in row.items() if k not in TIMING_KEYS and k != "run_dir"}


# --------------------------------------------------------------------------- reading run dirs
def read_json(path: Path, error: type[Exception] = ValueError) -> Any:
    """Parse a JSON file read through the bounded reader (:mod:`gpcbench._files`)."""
    text = read_text_bounded(path, MAX_JSON_BYTES, "JSON", error)
    return _parse_json(text, path, error)


def _parse_json(text: str, where: Any, error: type[Exception]) -> Any:
    try:
        return json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise error(f"{where}: not valid JSON ({printable(str(exc)[:80])})") from None


def read_store_json(store: Store, rel: str, error: type[Exception] = ValueError) -> Any:
    """Parse the JSON file ``rel`` of a store (local: the bounded reader; remote: size-checked first)."""
    if store.local:
        return read_json(store.local_path(rel), error)
    try:
        raw = store.read_bytes(rel, MAX_JSON_BYTES, "JSON")
    except ValueError as exc:
        raise error(str(exc)) from None
    return _parse_json(raw.decode("utf-8", "replace"), f"{store.url}/{rel}", error)


def read_variant(run_dir: Path | Store, config_sha256: str, rel: str = "") -> dict[str, Any] | None:
    """Read the metrics of a variant directory written for this exact config, else None.

    ``run_dir`` is a path, or a store with the variant at ``rel`` in it. A directory that is not
    complete (on object storage: without its marker) is absent. A symlink in place of the directory
    (or of its files) is not followed: a variant's files must be the directory's own.
    """
    store = run_dir if isinstance(run_dir, Store) else Store(run_dir)
    if not store.complete(rel):
        return None
    try:
        if not all(store.is_file(f"{rel}/{name}".lstrip("/")) for name in ("meta.json", "metrics.json")):
            return None
        meta = read_store_json(store, f"{rel}/meta.json".lstrip("/"))
        metrics = read_store_json(store, f"{rel}/metrics.json".lstrip("/"))
    except ValueError:
        return None
    if not isinstance(meta, dict) or not isinstance(metrics, dict):
        return None
    if meta.get("config_sha256") != config_sha256:
        return None
    return metrics


def read_manifest(directory: Path | Store) -> dict[str, Any]:
    """Read the sweep.json of a sweep directory (ConfigError if it is not one)."""
    store = directory if isinstance(directory, Store) else Store(directory)
    if store.local and not store.local_path().is_dir():
        raise ConfigError(f"{store}: no such sweep directory")
    if not store.exists(MANIFEST):
        raise ConfigError(f"{store}: not a sweep directory (no {MANIFEST})")
    data = read_store_json(store, MANIFEST, ConfigError)
    problem = _manifest_problem(data)
    if problem:
        raise ConfigError(f"{store.url}/{MANIFEST}: not a gpcbench sweep manifest ({problem})")
    return data


def _manifest_problem(data: Any) -> str | None:
    """Say what makes ``data`` not a sweep.json this version writes (None if nothing).

    Every name that becomes a path (a variant's directory) must be one :func:`variant_name`
    makes: no separator, no ``..``, not hidden, so merge can never write outside ``--out``.
    """
    if not isinstance(data, dict):
        return f"expected a JSON object, got {type(data).__name__}"
    kinds = {"spec_sha256": str, "sweep": str, "fields": list, "gates": list, "variants": list}
    for key, kind in kinds.items():
        if not isinstance(data.get(key), kind):
            return f"{key}: expected a {kind.__name__}"
    if not all(isinstance(f, str) for f in data["fields"]):
        return "fields: expected strings"
    names, indices = set(), set()
    for i, v in enumerate(data["variants"]):
        if not isinstance(v, dict):
            return f"variants.{i}: expected an object"
        name, index = v.get("name"), v.get("index")
        if not isinstance(index, int) or isinstance(index, bool) or index < 0 or index in indices:
            return f"variants.{i}.index: expected a new integer >= 0"
        if not isinstance(name, str) or not VARIANT_NAME.fullmatch(name) or ".." in name or name in names:
            return f"variants.{i}.name: {printable(repr(name))[:80]} is not a variant directory name"
        if not isinstance(v.get("overrides"), dict) or not isinstance(v.get("config_sha256"), str):
            return f"variants.{i}: expected overrides (object) and config_sha256 (string)"
        names.add(name)
        indices.add(index)
    for i, g in enumerate(data["gates"]):
        if not isinstance(g, dict) or not isinstance(g.get("label"), str) or not isinstance(g.get("when"), dict):
            return f"gates.{i}: expected label (string) and when (object)"
        try:
            parse_condition(g.get("check"))  # type: ignore[arg-type]  # checked: raises on a non-string
        except ValueError as exc:
            return f"gates.{i}.check: {printable(str(exc))[:120]}"
        ix = g.get("variants")
        if not isinstance(ix, list) or not all(isinstance(j, int) and j in indices for j in ix):
            return f"gates.{i}.variants: expected indices of the variants"
    return None


# --------------------------------------------------------------------------- writing
def _csv_value(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    if isinstance(value, dict | list):
        return json.dumps(value, separators=(",", ":"))
    return str(value)


def write_outputs(out: Path | Store, manifest: dict[str, Any], rows: list[dict[str, Any]]) -> tuple[list, list]:
    """Write summary.csv/json, gates.json/md and the figures; return (gate results, figures).

    On object storage they are written into a local temporary folder, then uploaded one file
    (one whole object) at a time; the figures are returned as URLs.
    """
    store = out if isinstance(out, Store) else Store(out)
    if store.local:
        return _write_outputs(store.local_path(), manifest, rows)
    with tempfile.TemporaryDirectory(prefix="gpcbench-summary-") as tmp:
        gates, figures = _write_outputs(Path(tmp), manifest, rows)
        store.upload("", Path(tmp))
    return gates, [f"{store.url}/{Path(f).relative_to(tmp).as_posix()}" for f in figures]


def _write_outputs(out: Path, manifest: dict[str, Any], rows: list[dict[str, Any]]) -> tuple[list, list[Path]]:
    rows = sorted(rows, key=lambda r: r["index"])
    gates = evaluate_gates(manifest["gates"], rows)
    fields = list(manifest["fields"])
    columns = [*ROW_COLUMNS[:3], *fields, *ROW_COLUMNS[3:], *METRIC_KEYS]
    with replacing(out / "summary.csv") as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(columns)
        for row in rows:
            writer.writerow([_csv_value(row.get(c)) for c in columns])
    completed = sum(r["status"] == "completed" for r in rows)
    gates_ok = all(g["status"] != "fail" for g in gates)
    write_json(
        out / "summary.json",
        {
            "sweep": manifest["sweep"],
            "spec_sha256": manifest["spec_sha256"],
            "shard": manifest.get("shard"),
            "variants": len(rows),
            "completed": completed,
            "not_completed": len(rows) - completed,
            "gates_passed": gates_ok,
            "passed": gates_ok and completed == len(rows),
            "rows": rows,
        },
    )
    write_json(out / "gates.json", {"sweep": manifest["sweep"], "passed": gates_ok, "gates": gates})
    with replacing(out / "gates.md") as tmp:
        tmp.write_text(gates_markdown(manifest["sweep"], gates, rows), encoding="utf-8")
    from gpcbench.sweep.figures import write_sweep_figures

    figures = write_sweep_figures(rows, manifest, out / "figures")
    return gates, figures


def format_number(value: Any) -> str:
    """Short text of a metric value."""
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _detail(gate: dict[str, Any]) -> str:
    parts = [f"{gate[k]} {k}" for k in ("failed", "missing") if gate[k]]
    return f" ({', '.join(parts)})" if parts else ""


def condition_text(gate: dict[str, Any]) -> str:
    """``check`` and the ``when`` clause of a gate result: ``steps == 300 when controller.variant=absolute``."""
    where = ", ".join(f"{k}={format_value(v)}" for k, v in gate["when"].items())
    return gate["check"] + (f" when {where}" if where else "")


def gates_markdown(sweep: str, gates: list[dict[str, Any]], rows: list[dict[str, Any]]) -> str:
    """Write the gate report as Markdown."""
    cell = markdown_cell
    lines = [f"# Gates: {cell(sweep)}", ""]
    if gates:
        lines += [
            "| gate | condition | checked | result | worst value | worst variant |",
            "| --- | --- | ---: | --- | ---: | --- |",
        ]
        for g in gates:
            result = g["status"].upper() + _detail(g)
            lines.append(
                f"| {cell(g['gate'])} | {cell(condition_text(g), code=True)} | {g['checked']} | {result} "
                f"| {format_number(g['worst_value'])} | {cell(g['worst_variant'] or '-')} |"
            )
        for g in gates:
            names = g.get("failed_variants") or []
            if names:
                shown = ", ".join(cell(n, code=True) for n in names[:50])
                more = f" and {len(names) - 50} more" if len(names) > 50 else ""
                lines += ["", f"{cell(g['gate'])} failed in {len(names)}: {shown}{more}"]
    else:
        lines.append("No gates.")
    bad = [r for r in rows if r["status"] != "completed"]
    lines += ["", f"{len(rows) - len(bad)} of {len(rows)} variants completed."]
    if bad:
        lines += ["", "| variant | status | reason |", "| --- | --- | --- |"]
        lines += [f"| {cell(r['name'])} | {cell(r['status'])} | {cell(r['stop_reason'] or '')} |" for r in bad]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- merging shards
def confined(root: Path, name: str, what: str) -> Path:
    """``root / name`` resolved, after checking it stays a direct child of ``root`` (a resolved path).

    Raises
    ------
    ConfigError
        ``name`` would lead anywhere else (``..``, a separator, an absolute path, a symlink out).
    """
    target = (root / name).resolve()
    if target.parent != root or target.name != name:
        raise ConfigError(f"{what} {root}: the name {printable(repr(name))} leads outside {root}")
    return target


def merge_sweeps(dirs: list[Path] | list[str], out: Path | str) -> SweepResult:
    """Combine the outputs of sweep shards (or partial runs) into one sweep directory.

    Parameters
    ----------
    dirs : list of path or URL
        Sweep directories of one sweep (their sweep.json must agree); local or fsspec URLs.
    out : path or URL
        Merged sweep directory; variant run directories are copied into ``out/runs``
        (published complete or absent, :mod:`gpcbench.storage`).

    Returns
    -------
    SweepResult
        Rows for every variant of the sweep; a variant found in no input is ``missing``.

    Raises
    ------
    ConfigError
        An input is not a sweep directory, or the inputs belong to different sweeps.
    """
    if not dirs:
        raise ConfigError("sweep merge: give at least one sweep directory")
    sources = [Store(d, "sweep merge") for d in dirs]
    target_store = Store(out)
    manifests = [read_manifest(d) for d in sources]
    first = manifests[0]
    for d, m in zip(sources, manifests, strict=True):
        if m["spec_sha256"] != first["spec_sha256"]:
            raise ConfigError(
                f"{d}: a different sweep ({m['sweep']}, spec {m['spec_sha256'][:8]}) than "
                f"{sources[0]} ({first['sweep']}, spec {first['spec_sha256'][:8]})"
            )
    if target_store.local:
        local_out = target_store.local_path()
        if local_out.exists() and not local_out.is_dir():
            raise ConfigError(f"--out {local_out}: exists and is not a directory")
    if target_store.exists(MANIFEST) and read_manifest(target_store)["spec_sha256"] != first["spec_sha256"]:
        raise ConfigError(f"--out {target_store}: holds a different sweep; choose another --out")
    if target_store.local:
        (target_store.local_path() / RUNS).mkdir(parents=True, exist_ok=True)
    rows = []
    for variant in first["variants"]:
        rel = f"{RUNS}/{variant['name']}"
        found: tuple[Store, dict] | None = None
        for d in sources:
            metrics = read_variant(d, variant["config_sha256"], rel)
            if metrics is not None and (found is None or metrics.get("status") == "completed"):
                found = (d, metrics)
                if metrics.get("status") == "completed":
                    break
        if found is None:
            rows.append(
                make_row(
                    variant,
                    first["fields"],
                    None,
                    status="missing",
                    stop_reason="no run directory for this variant in any input",
                )
            )
            continue
        source, metrics = found
        _copy_variant(source, target_store, variant["name"])
        rows.append(make_row(variant, first["fields"], metrics, run_dir=rel))
    manifest = {**first, "shard": None, "merged_from": [str(d) for d in sources]}
    target_store.write_json(MANIFEST, manifest)
    gates, figures = write_outputs(target_store, manifest, rows)
    where = target_store.local_path() if target_store.local else target_store.url
    return SweepResult(out=where, rows=rows, gates=gates, figures=figures)


def _copy_variant(source: Store, target: Store, name: str) -> None:
    """Copy the run directory ``runs/<name>`` of one sweep directory to another (nothing if it is the same)."""
    rel = f"{RUNS}/{name}"
    if source.local and target.local:
        out_runs = (target.local_path() / RUNS).resolve()
        dest = confined(out_runs, name, "--out")
        src = source.local_path(rel)
        if src.resolve() == dest:
            return
        if dest.is_symlink() or dest.is_file():
            dest.unlink()
        elif dest.exists():
            shutil.rmtree(dest)
        # symlinks inside a shard's run directory are copied as links, never followed
        shutil.copytree(src, dest, symlinks=True)
        return
    if source.url == target.url:
        return
    with tempfile.TemporaryDirectory(prefix="gpcbench-merge-") as tmp:
        local = source.download(rel, Path(tmp) / name)
        target.publish_dir(rel, local, replace=True)
