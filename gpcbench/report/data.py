"""Loading logged runs for reports: run.mcap and metrics.json into plain arrays.

A report reads nothing but ``run.mcap`` (time series, the resolved ``config.yaml`` attachment,
the ``gpcbench.run`` metadata and the ``/log`` events), ``metrics.json`` and, when the run was
analysed, ``loop.json`` (the linearized loop) of each run, so any old run can be re-plotted
(DESIGN.md, "Figures are made from run.mcap"). The config is read as
plain YAML, not validated against today's schema, so a run written by an older gpcbench still
reports.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gpcbench._files import MAX_JSON_BYTES, read_text_bounded
from gpcbench.config.load import parse_yaml
from gpcbench.errors import ConfigError, RunLogError
from gpcbench.log import topics
from gpcbench.log.reader import describe_error, read_run, run_file

__all__ = ["REPORT_TOPICS", "STAGES", "RunRecord", "constraint_bounds", "load_run", "load_runs", "run_label",
           "format_number"]

_REF, _STATE, _ERR, _FORCE, _STATS = (topics.reference, topics.state, topics.tracking_error,
                                      topics.drive_force, topics.controller_stats)

#: The topics a report decodes (``read_run`` skips the rest).
REPORT_TOPICS = tuple(topic.name for topic in (_REF, _STATE, _ERR, _FORCE, _STATS))

#: Stages of the controller step, in execution order (``/controller/stats`` ``stages.*``).
STAGES = topics.STATS_STAGES


@dataclass
class RunRecord:
    """One logged run as the report draws it: SI arrays on one time base.

    Attributes
    ----------
    run_dir : Path
        The run directory.
    run_id : str
        The run's id (``gpcbench.run`` metadata), else the directory name.
    name : str
        Run name (the config's name unless ``--name`` was given).
    controller : str
        ``gpc-absolute``, ``gpc-incremental`` or ``psd``.
    label : str
        Legend label: controller, variant and key parameters (unique within one report).
    config : dict
        The resolved config as plain YAML data (empty if the attachment is missing).
    metrics : dict
        metrics.json (empty if the file is missing).
    sample_time : float
        t_s [s].
    max_drive_force : float or None
        Saturation limit of the drive forces [N].
    steady_state_window : float or None
        Length of the steady-state window at the end of the run [s].
    t : (n,) ndarray
        Simulated time [s].
    ref : (n, 3) ndarray
        Reference pose x, z [m], psi [rad].
    pose : (n, 3) ndarray
        True platform pose x, z [m], psi [rad].
    error : (n, 3) ndarray
        Reference minus true pose: e_x, e_z [m], e_psi [rad].
    position_error : (n,) ndarray
        Euclidean position error [m].
    applied, commanded : (n, 4) ndarray
        Drive forces after and before saturation [N].
    saturated : (n, 4) ndarray of bool
        The drive force was clipped.
    internal_force : (n,) ndarray
        Null-space (preload) force [N].
    step_time_us : (n,) ndarray
        Whole controller step [µs].
    cost : (n,) ndarray
        Criterion value (NaN for PSD) [-].
    stages : dict of str to (n,) ndarray
        Time per stage of the step [µs] (NaN where the stage did not run).
    events : list of dict
        The ``/log`` messages (``foxglove.Log``).
    meta : dict of str to str
        The ``gpcbench.run`` metadata record (run_id, controller, seed, git_commit, ...).
    loop : dict or None
        ``loop.json``, the linearized loop of a run made with ``--analyze``
        (:meth:`gpcbench.analysis.LoopAnalysis.record`); None without one.
    """

    run_dir: Path
    run_id: str
    name: str
    controller: str
    label: str
    config: dict
    metrics: dict
    sample_time: float
    max_drive_force: float | None
    steady_state_window: float | None
    t: np.ndarray
    ref: np.ndarray
    pose: np.ndarray
    error: np.ndarray
    position_error: np.ndarray
    applied: np.ndarray
    commanded: np.ndarray
    saturated: np.ndarray
    internal_force: np.ndarray
    step_time_us: np.ndarray
    cost: np.ndarray
    stages: dict[str, np.ndarray] = field(default_factory=dict)
    events: list[dict] = field(default_factory=list)
    meta: dict[str, str] = field(default_factory=dict)
    loop: dict | None = None

    @property
    def status(self) -> str:
        """Status from metrics.json (``unknown`` without one)."""
        return str(self.metrics.get("status") or "unknown")

    @property
    def is_gpc(self) -> bool:
        """The run used a GPC controller (and so has a cost)."""
        return self.controller.startswith("gpc")


def _get(tree: dict, dotted: str, default=None):
    node = tree
    for key in dotted.split("."):
        if not isinstance(node, dict) or key not in node:
            return default
        node = node[key]
    return node


def format_number(value, digits: int = 3) -> str:
    """Format a short number for labels and tables: ``5e-6``, ``5000``, ``0.16``.

    Parameters
    ----------
    value : float, int, list or None
        Lists are joined with ``/``; None becomes ``-``.
    digits : int
        Significant digits.
    """
    if value is None:
        return "-"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, list | tuple):
        return "/".join(format_number(v, digits) for v in value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "NaN"
        if value == 0 or 1e-3 <= abs(value) < 1e6:
            # 5000.0 -> 5000, 0.16 -> 0.16 (no exponent in the everyday range)
            return np.format_float_positional(value, precision=digits, unique=True,
                                              fractional=False, trim="-")
        mantissa, exponent = f"{value:.{digits - 1}e}".split("e")
        mantissa = mantissa.rstrip("0").rstrip(".") if "." in mantissa else mantissa
        return f"{mantissa}e{int(exponent)}"  # 5e-06 -> 5e-6
    return str(value)


def run_label(config: dict, controller: str = "") -> str:
    """Legend label naming the controller, its variant and key parameters.

    Parameters
    ----------
    config : dict
        Resolved config (plain YAML data); only ``controller.*`` is read.
    controller : str
        Fallback when the config has no controller section (``gpc-incremental``, ``psd``).

    Returns
    -------
    str
        e.g. ``GPC incremental N=10 Nu=9 No=1 λu=5e-6 s/N`` or ``PSD Kp=5000 N/m, Ti=0.16 s, Td=0.064 s``;
        every weight with its unit (λu: 1/N absolute, s/N incremental).

    Examples
    --------
    >>> run_label({"controller": {"type": "psd", "gain": 5000.0, "integral_time": 0.16,
    ...                           "derivative_time": 0.064}})
    'PSD Kp=5000 N/m, Ti=0.16 s, Td=0.064 s'
    >>> run_label({"controller": {"type": "gpc", "variant": "absolute", "prediction_horizon": 10,
    ...                           "input_weight": 3e-5}})
    'GPC absolute N=10 Nu=10 No=0 λu=3e-5 1/N'
    """
    section = config.get("controller")
    ctrl: dict = section if isinstance(section, dict) else {}
    kind = ctrl.get("type") or ("psd" if controller == "psd" else "gpc" if controller else "")
    if kind == "psd":
        ti = ctrl.get("integral_time", "?")
        parts = [f"PSD Kp={format_number(ctrl.get('gain', '?'))} N/m",
                 f"Ti={'∞' if ti is None else format_number(ti)} s",
                 f"Td={format_number(ctrl.get('derivative_time', '?'))} s"]
        return ", ".join(parts) + (" +Fg" if ctrl.get("gravity_feedforward") else "")
    if kind == "gpc":
        variant = ctrl.get("variant") or controller.removeprefix("gpc-") or "?"
        n = ctrl.get("prediction_horizon", "?")
        nu = ctrl.get("control_horizon")
        parts = ["GPC", str(variant), f"N={n}", f"Nu={n if nu is None else nu}",
                 f"No={ctrl.get('insensitivity_horizon', 0)}",
                 # λu weighs u [N] (absolute) or u' [N/s] (incremental): its unit tells them apart
                 f"λu={format_number(ctrl.get('input_weight', '?'))} {'s/N' if variant == 'incremental' else '1/N'}"]
        wy = ctrl.get("output_weight", 1.0)
        if wy not in (1, 1.0):
            parts.append(f"λy={format_number(wy)} (1/m, 1/rad)")
        if ctrl.get("inputs", "drives") != "drives":
            parts.append(str(ctrl["inputs"]))
        return " ".join(parts)
    return controller or "unknown controller"


def _mcap_path(path: Path) -> Path:
    if path.is_dir() or path.suffix == ".mcap" or path.exists():
        return run_file(path)
    raise RunLogError(f"{path}: no such run directory")


def _read_metrics(run_dir: Path, name: str = "metrics.json") -> dict:
    path = run_dir / name
    if not path.exists() and not path.is_symlink():
        return {}
    text = read_text_bounded(path, MAX_JSON_BYTES, "JSON", RunLogError)
    try:
        metrics = json.loads(text)
    except ValueError as exc:
        raise RunLogError(f"{path}: not valid JSON ({describe_error(exc)})") from None
    if not isinstance(metrics, dict):
        raise RunLogError(f"{path}: expected a JSON object, found {type(metrics).__name__}")
    return metrics


def _read_config(attachments: dict[str, bytes], mcap: Path) -> dict:
    raw = attachments.get("config.yaml")
    if raw is None:
        return {}
    try:
        config = parse_yaml(raw.decode("utf-8"), f"{mcap}: config.yaml attachment")
    except ConfigError as exc:
        raise RunLogError(str(exc)) from None
    except UnicodeDecodeError as exc:
        raise RunLogError(f"{mcap}: the config.yaml attachment is not valid YAML "
                          f"({describe_error(exc)})") from None
    return config if isinstance(config, dict) else {}


def _optional_float(value) -> float | None:
    try:
        out = float(value)
    except (TypeError, ValueError):
        return None
    return out if math.isfinite(out) else None


def constraint_bounds(run: RunRecord) -> tuple[np.ndarray, np.ndarray, str | None] | None:
    """Force bounds [N] (4,), (4,) of a constrained GPC run and a description of its preload.

    From ``controller.constraints`` of the run's config; default preload signs are read off the
    first commanded forces (the preload holds every drive in its sign). None without constraints.
    """
    c = _get(run.config, "controller.constraints")
    if not isinstance(c, dict):
        return None
    fmax = c.get("drive_force_max")
    lo, hi = np.full(4, -np.inf), np.full(4, np.inf)
    if isinstance(fmax, list | tuple):
        lo, hi = np.array([p[0] for p in fmax], dtype=float), np.array([p[1] for p in fmax], dtype=float)
    elif fmax is not None:
        lo, hi = np.full(4, -float(fmax)), np.full(4, float(fmax))
    text = None
    pre = c.get("preload")
    if isinstance(pre, dict) and pre.get("min_force") is not None:
        m = float(pre["min_force"])
        signs = pre.get("signs")
        s = np.sign(run.commanded[0]) if signs is None and len(run.commanded) else np.array(signs or [1] * 4)
        lo = np.where(s > 0, np.maximum(lo, m), lo)
        hi = np.where(s < 0, np.minimum(hi, -m), hi)
        text = f"preload s·F ≥ {m:g} N, s = [{' '.join('+' if v > 0 else '−' for v in s)}]"
    return lo, hi, text


def load_run(path: str | Path) -> RunRecord:
    """Read one run directory (its run.mcap and metrics.json) for a report.

    Parameters
    ----------
    path : str or Path
        A run directory, or a run.mcap file (its folder is then the run directory).

    Returns
    -------
    RunRecord

    Raises
    ------
    RunLogError
        The directory or run.mcap is missing, run.mcap is truncated or corrupt or lacks a
        topic the report needs, or metrics.json is not valid JSON. One line, naming the file.
    """
    path = Path(path)
    mcap = _mcap_path(path)
    run_dir = mcap.parent
    if mcap.name == "plan.mcap":
        raise RunLogError(
            f"{run_dir}: a plan directory (gpcbench plan), not a run: its figures are in {run_dir / 'figures'} "
            "(report plan directories on their own to redraw them); "
            "to see the plan tracked, run a config with trajectory: {type: planned} (e.g. "
            "configs/examples/plan-and-track.yaml) and report that run")
    data = read_run(mcap, topics=REPORT_TOPICS)
    config = _read_config(data.attachments, mcap)
    metrics = _read_metrics(run_dir)
    meta = data.metadata.get("gpcbench.run", {})
    ref, state = data.topics[_REF.name], data.topics[_STATE.name]
    err, force, stats = data.topics[_ERR.name], data.topics[_FORCE.name], data.topics[_STATS.name]
    t = _REF.field("t")
    # An interrupted run may stop between topics of its last sample: cut to the shortest.
    n = min(len(ref[t]), len(state[t]), len(err[t]), len(force[t]), len(stats[t]))
    if n == 0:
        raise RunLogError(f"{mcap}: the run has no samples to plot")

    def cols(topic: dict, names: Sequence[str]) -> np.ndarray:
        return np.column_stack([np.asarray(topic[k][:n], dtype=float) for k in names])

    def column(columns: dict, name: str) -> np.ndarray:
        return np.asarray(columns[name][:n], dtype=float)

    def per_drive(name: str, dtype=float) -> np.ndarray:
        values = np.asarray(force[_FORCE.field(name)][:n], dtype=dtype)
        return values.reshape(n, -1)

    controller = str(meta.get("controller") or metrics.get("controller") or "")
    sample_time = (_optional_float(meta.get("sample_time_ns")) or math.nan) * 1e-9
    if not math.isfinite(sample_time):
        sample_time = (_optional_float(metrics.get("sample_time_s"))
                       or _optional_float(_get(config, "simulation.sample_time")) or math.nan)
    stages = {s: column(stats, f"stages.{s}") for s in STAGES if f"stages.{s}" in stats}
    return RunRecord(
        run_dir=run_dir,
        run_id=str(meta.get("run_id") or run_dir.name),
        name=str(meta.get("name") or config.get("name") or run_dir.name),
        controller=controller,
        label=run_label(config, controller),
        config=config,
        metrics=metrics,
        sample_time=sample_time,
        max_drive_force=_optional_float(_get(config, "simulation.safety.max_drive_force")),
        steady_state_window=_optional_float(_get(config, "simulation.steady_state_window")),
        t=column(ref, t),
        ref=cols(ref, topics.POSE),
        pose=cols(state, topics.POSE),
        error=cols(err, topics.ERROR),
        position_error=column(err, _ERR.field("position")),
        applied=per_drive("applied"),
        commanded=per_drive("commanded"),
        saturated=per_drive("saturated", dtype=bool),
        internal_force=column(force, _FORCE.field("internal_force")),
        step_time_us=column(stats, _STATS.field("step_time_us")),
        cost=column(stats, _STATS.field("cost")),
        stages=stages,
        events=list(data.events),
        meta=dict(meta),
        loop=_read_metrics(run_dir, "loop.json") or None,
    )


def load_runs(paths: Iterable[str | Path]) -> list[RunRecord]:
    """Load several runs and make their legend labels unique.

    Runs whose labels coincide (same controller and parameters) get their run name appended,
    and a counter if the names coincide too.

    Parameters
    ----------
    paths : iterable of str or Path
        Run directories (or run.mcap files).

    Returns
    -------
    list of RunRecord
        In the order given.
    """
    runs = [load_run(p) for p in paths]
    if not runs:
        raise RunLogError("no run directories given")
    for attr in ("name", "run_id"):
        labels = [r.label for r in runs]
        for run in runs:
            if labels.count(run.label) > 1:
                run.label = f"{run.label} [{getattr(run, attr)}]"
    labels = [r.label for r in runs]
    for i, run in enumerate(runs):
        if labels.count(run.label) > 1:
            run.label = f"{run.label} #{i + 1}"
    return runs
