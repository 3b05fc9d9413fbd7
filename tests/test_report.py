"""Reports: loading runs, figure structure (never pixels), report.md/metrics.csv, the CLI.

``tests/data/golden-run/`` is a short run (incremental GPC, point-to-point 0.5 s + 0.5 s hold,
50 samples) written by an earlier gpcbench; reporting it keeps old runs reportable. Regenerate
it only when the run.mcap format changes on purpose:

    gpcbench run configs/paper/incremental.yaml --out /tmp/g --no-report -q --name golden-run \\
        --set 'trajectory={type: point, duration: 0.5, hold: 0.5}' \\
        --set simulation.steady_state_window=0.2
    cp /tmp/g/*/{config.yaml,meta.json,metrics.json,run.mcap} tests/data/golden-run/
"""

from __future__ import annotations

import csv
import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest
from support.figures import text_outside
from typer.testing import CliRunner

from gpcbench.cli import app
from gpcbench.errors import ConfigError, RunLogError
from gpcbench.report import (
    build_figures,
    controller_figure,
    load_run,
    load_runs,
    overview_figure,
    parse_formats,
    run_label,
    write_report,
)
from gpcbench.report.data import format_number

GOLDEN = Path(__file__).parent / "data" / "golden-run"
OVERVIEW_AXES = ("path", "position_error", "rotation", "rotation_error", "drive1", "drive2",
                 "drive3", "drive4", "internal_force")
TIME_AXES = OVERVIEW_AXES[1:]


@pytest.fixture(scope="module")
def golden():
    return load_run(GOLDEN)


@pytest.fixture
def golden_copy(tmp_path):
    """A writable copy of the golden run."""
    dst = tmp_path / "golden-run"
    shutil.copytree(GOLDEN, dst)
    return dst


def axes_by_label(fig):
    return {ax.get_label(): ax for ax in fig.axes if ax.get_label()}


def data_lines(ax):
    """Lines with more than one point (curves, not markers or axhlines)."""
    return [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 2]


def read_csv(path):
    with path.open(encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


def with_changes(run, **arrays):
    return dataclasses.replace(run, **arrays)


# --- labels and numbers ------------------------------------------------------------------------

def test_labels_name_controller_variant_and_key_parameters():
    gpc = {"controller": {"type": "gpc", "variant": "incremental", "prediction_horizon": 10,
                          "control_horizon": 9, "insensitivity_horizon": 1,
                          "output_weight": 1.0, "input_weight": 5.0e-6}}
    assert run_label(gpc) == "GPC incremental N=10 Nu=9 No=1 λu=5e-6 s/N"
    psd = {"controller": {"type": "psd", "gain": 5000.0, "integral_time": 0.16,
                          "derivative_time": 0.064}}
    assert run_label(psd) == "PSD Kp=5000 N/m, Ti=0.16 s, Td=0.064 s"
    # Nu defaults to N; a non-default output weight is shown.
    absolute = {"controller": {"type": "gpc", "variant": "absolute", "prediction_horizon": 12,
                               "control_horizon": None, "input_weight": 3e-5,
                               "output_weight": 2.0}}
    assert run_label(absolute) == "GPC absolute N=12 Nu=12 No=0 λu=3e-5 1/N λy=2 (1/m, 1/rad)"
    # A run without a config section still gets a label.
    assert run_label({}, "psd").startswith("PSD")
    assert run_label({}, "gpc-absolute").startswith("GPC absolute")


@pytest.mark.parametrize("value, text", [(5000.0, "5000"), (0.16, "0.16"), (5e-6, "5e-6"),
                                         (3.0e-5, "3e-5"), (5e-4, "5e-4"), (0.0, "0"),
                                         (12, "12"), (None, "-"), ([1e-5, 2e-5], "1e-5/2e-5")])
def test_format_number(value, text):
    assert format_number(value) == text


def test_parse_formats():
    assert parse_formats("png, SVG,png") == ("png", "svg")
    assert parse_formats(["pdf"]) == ("pdf",)
    with pytest.raises(ConfigError, match="--format jpg: expected .*png, svg, pdf"):
        parse_formats("png,jpg")
    with pytest.raises(ConfigError, match="--format"):
        parse_formats("")


# --- loading -----------------------------------------------------------------------------------

def test_golden_run_loads_onto_one_time_base(golden):
    n = len(golden.t)
    assert n == golden.metrics["steps"] == 50
    assert golden.controller == "gpc-incremental"
    assert golden.label == "GPC incremental N=10 Nu=9 No=1 λu=5e-6 s/N"
    assert golden.sample_time == pytest.approx(0.02)
    assert golden.max_drive_force == pytest.approx(160.0)
    for name in ("ref", "pose", "error"):
        assert getattr(golden, name).shape == (n, 3)
    for name in ("applied", "commanded", "saturated"):
        assert getattr(golden, name).shape == (n, 4)
    assert golden.saturated.dtype == bool
    assert set(golden.stages) == {"kinematics", "observer", "composition", "linearization", "discretization",
                                  "prediction", "solve"}
    # The logged error is reference minus true pose.
    np.testing.assert_allclose(golden.error, golden.ref - golden.pose, atol=1e-12)
    assert golden.run_id.endswith("golden-run_330871e7")


def test_equal_labels_are_made_unique(golden_copy, tmp_path):
    other = tmp_path / "again"
    shutil.copytree(golden_copy, other)
    runs = load_runs([golden_copy, other])
    labels = [r.label for r in runs]
    assert len(set(labels)) == 2
    assert all(label.startswith("GPC incremental N=10") for label in labels)


def test_missing_and_broken_runs_raise_one_line_errors(tmp_path, golden_copy):
    with pytest.raises(RunLogError, match="no such run directory"):
        load_run(tmp_path / "nope")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(RunLogError, match="run.mcap: no such file"):
        load_run(empty)
    mcap = golden_copy / "run.mcap"
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    with pytest.raises(RunLogError, match="truncated") as info:
        load_run(golden_copy)
    assert "\n" not in str(info.value)


def test_bad_metrics_json_is_an_error_and_a_missing_one_is_not(golden_copy):
    (golden_copy / "metrics.json").write_text("{not json", encoding="utf-8")
    with pytest.raises(RunLogError, match="metrics.json: not valid JSON"):
        load_run(golden_copy)
    (golden_copy / "metrics.json").unlink()
    run = load_run(golden_copy)
    assert run.metrics == {} and run.status == "unknown"


# --- figures: structure ------------------------------------------------------------------------

def test_single_run_overview_has_the_paper_layout(golden):
    fig = overview_figure([golden])
    axes = axes_by_label(fig)
    assert set(OVERVIEW_AXES) <= set(axes)
    assert "GPC incremental N=10 Nu=9 No=1 λu=5e-6 s/N" in fig.get_suptitle()
    assert "20 ms" in fig.get_suptitle()
    path = axes["path"]
    assert (path.get_xlabel(), path.get_ylabel()) == ("x [mm]", "z [mm]")
    assert {"reference", "true pose"} <= set(path.get_legend_handles_labels()[1])
    assert len(data_lines(path)) == 2
    # Every panel says what it shows, with its unit.
    for name in OVERVIEW_AXES:
        ax = axes[name]
        if not name.startswith("drive"):
            assert ax.get_title(loc="left"), name
        assert "[" in ax.get_ylabel() and "]" in ax.get_ylabel(), name
    assert axes["drive1"].get_title(loc="left").startswith("drive forces")
    # Time shares one axis per column; only the bottom panels carry the label.
    assert axes["rotation_error"].get_xlabel() == "time [s]"
    assert axes["internal_force"].get_xlabel() == "time [s]"
    assert axes["position_error"].get_xlabel() == ""
    # Signed e_x, e_z and |e| for one run; one curve per drive.
    assert len(data_lines(axes["position_error"])) == 3
    for d in range(1, 5):
        assert len(data_lines(axes[f"drive{d}"])) == 1
        assert axes[f"drive{d}"].get_ylabel() == f"drive {d} [N]"
    colors = {data_lines(axes[f"drive{d}"])[0].get_color() for d in range(1, 5)}
    assert len(colors) == 4


def test_error_units_are_the_same_in_single_run_figures_and_overlays(golden):
    """µm / µrad in every figure (single runs and overlays), mm / mrad only for a diverging run."""
    other = with_changes(golden, run_id="other", label=golden.label + " [other]",
                         position_error=golden.position_error * 4, error=golden.error * 4)
    for runs in ([golden], [golden, other]):
        axes = axes_by_label(overview_figure(runs))
        assert "[µm]" in axes["position_error"].get_ylabel(), len(runs)
        assert "[µrad]" in axes["rotation_error"].get_ylabel(), len(runs)
    large = with_changes(golden, error=golden.error * 1e3, position_error=golden.position_error * 1e3)
    assert golden.metrics["tracking"]["position_max_mm"] * 1e3 > 10  # beyond the switch to mm
    assert "[mm]" in axes_by_label(overview_figure([large]))["position_error"].get_ylabel()
    assert "[mm]" in axes_by_label(overview_figure([golden, large]))["position_error"].get_ylabel()


def test_overlay_log_axes_show_labelled_decades_as_plain_numbers(golden):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    # errors within a factor of 2 of each other: a log axis over less than a decade would
    # show only minor ticks (2×10⁻¹, 3×10⁻¹)
    flat = with_changes(golden, position_error=np.full(len(golden.t), 2e-4),
                        error=np.tile([2e-4, 0.0, 3e-4], (len(golden.t), 1)))
    other = with_changes(flat, run_id="other", label=golden.label + " [other]",
                         position_error=flat.position_error * 1.5, error=flat.error * 1.5)
    fig = overview_figure([flat, other])
    FigureCanvasAgg(fig).draw()
    for name in ("position_error", "rotation_error"):
        ax = axes_by_label(fig)[name]
        lo, hi = ax.get_ylim()
        shown = [t for t in ax.get_yticks() if lo <= t <= hi]
        assert len(shown) >= 2, (name, shown)
        labels = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
        assert labels and all("10^" not in x and "times" not in x and "×" not in x for x in labels), labels


def test_coinciding_drive_forces_are_drawn_as_differences_from_the_median(golden):
    ripple = golden.applied + 0.3 * np.sin(np.arange(len(golden.t)))[:, None]
    runs = [with_changes(golden, run_id="a", label="a"), with_changes(golden, run_id="b", label="b",
                                                                      applied=ripple),
            with_changes(golden, run_id="c", label="c", applied=golden.applied + 1e-3)]
    axes = axes_by_label(overview_figure(runs))
    assert "drive_forces" in axes and "median" in axes["drive_forces"].get_title(loc="left")
    for d in range(1, 5):
        lines = data_lines(axes[f"drive{d}"])
        assert len(lines) == len(runs)
        # the ringing run stands out, the two that agree lie near zero
        peaks = [float(np.max(np.abs(ln.get_ydata()))) for ln in lines]
        assert peaks[1] > 0.25 and peaks[0] < 0.01 and peaks[2] < 0.01, peaks
        assert axes[f"drive{d}"].get_ylabel() == f"ΔF{d} [N]"
    # forces that do not coincide stay an overlay of absolute forces
    apart = [runs[0], with_changes(golden, run_id="d", label="d", applied=golden.applied * 3)]
    axes = axes_by_label(overview_figure(apart))
    assert "drive_forces" not in axes and axes["drive1"].get_ylabel() == "drive 1 [N]"


def test_the_path_panel_magnifies_deviations_too_small_to_see(golden):
    from gpcbench.report.overview import path_magnification

    close = with_changes(golden, pose=golden.ref + 0.1 * (golden.pose - golden.ref))
    k = path_magnification([close])
    deviation = np.hypot(*(close.pose[:, :2] - close.ref[:, :2]).T).max()
    extent = np.ptp(close.ref[:, :2], axis=0).max()
    assert k > 1 and 0.04 * extent < k * deviation <= 0.1 * extent
    ax = axes_by_label(overview_figure([close]))["path"]
    assert f"×{k}" in ax.get_title(loc="left")
    drawn = data_lines(ax)[1]  # reference first, then the run
    np.testing.assert_allclose(drawn.get_xdata(), 1e3 * (close.ref[:, 0] + k * (close.pose[:, 0] - close.ref[:, 0])))
    far = with_changes(golden, pose=golden.pose + [0.05 * extent, 0.0, 0.0])
    assert path_magnification([far]) == 1
    assert "×" not in axes_by_label(overview_figure([far]))["path"].get_title(loc="left")


def test_a_start_up_transient_does_not_swamp_the_error_axis(golden):
    position = golden.position_error.copy()
    error = golden.error.copy()
    position[:3] = 0.01  # a 10 mm spike in the first samples
    error[:3, 0] = 0.01
    fig = overview_figure([with_changes(golden, position_error=position, error=error)])
    ax = axes_by_label(fig)["position_error"]
    unit_scale = 1e3 if "[mm]" in ax.get_ylabel() else 1e6
    assert ax.get_ylim()[1] < 0.01 * unit_scale / 3
    assert "start-up peak 10 mm off scale" in ax.get_title(loc="right")


def test_saturation_limit_is_drawn_only_when_relevant(golden):
    axes = axes_by_label(overview_figure([golden]))
    assert "not reached" in axes["drive1"].get_title(loc="left")
    assert not any(len(ln.get_xdata()) == 2 and ln.get_ydata()[0] == 160.0
                   for ln in axes["drive1"].get_lines())
    saturated = golden.saturated.copy()
    saturated[10:20, 0] = True
    applied = golden.applied.copy()
    applied[10:20, 0] = 24.0
    run = with_changes(golden, saturated=saturated, applied=applied, max_drive_force=24.0)
    axes = axes_by_label(overview_figure([run]))
    assert "saturated at ±24 N in 10 samples" in axes["drive1"].get_title(loc="left")
    labels = axes["drive1"].get_legend_handles_labels()[1]
    assert {"applied", "commanded", "saturated", "limit ±24 N"} <= set(labels)
    assert axes["drive1"].get_ylim()[1] >= 24.0


def test_zero_internal_force_is_not_magnified_round_off(golden):
    run = with_changes(golden, internal_force=np.full(len(golden.t), 3e-15))
    ax = axes_by_label(overview_figure([run]))["internal_force"]
    assert ax.get_ylim() == (-1.0, 1.0)


def test_controller_figure_shows_step_time_against_the_deadline_and_the_cost(golden):
    axes = axes_by_label(controller_figure([golden]))
    step = axes["step_time"]
    assert step.get_yscale() == "log"
    assert step.get_ylabel() == "controller step [µs]"
    deadline = [ln for ln in step.get_lines() if ln.get_label().startswith("deadline")]
    assert len(deadline) == 1 and deadline[0].get_ydata()[0] == pytest.approx(20000.0)
    assert axes["cost"].get_yscale() == "log"
    assert len(data_lines(axes["cost"])) == 1
    assert axes["stages"].get_xlabel() == "median time per step [µs]"
    assert "GPC incremental" in controller_figure([golden]).get_suptitle()


def test_psd_has_no_cost_panel(golden):
    psd_config = {**golden.config, "controller": {"type": "psd", "gain": 5000.0,
                                                  "integral_time": 0.16, "derivative_time": 0.064}}
    run = with_changes(golden, controller="psd", config=psd_config,
                       label=run_label(psd_config), cost=np.full(len(golden.t), np.nan))
    fig = controller_figure([run])
    assert "cost" not in axes_by_label(fig)
    assert "PSD Kp=5000" in fig.get_suptitle()


def test_overlays_have_one_line_per_run_and_a_figure_legend(golden):
    psd_config = {**golden.config, "controller": {"type": "psd", "gain": 5000.0,
                                                  "integral_time": 0.16, "derivative_time": 0.064}}
    psd = with_changes(golden, controller="psd", config=psd_config, label=run_label(psd_config),
                       cost=np.full(len(golden.t), np.nan), run_id="psd-run",
                       position_error=golden.position_error * 3, error=golden.error * 3)
    other = with_changes(golden, run_id="other", label=golden.label + " [other]")
    runs = [golden, other, psd]
    figs = build_figures(runs)
    axes = axes_by_label(figs["overview"])
    assert axes["position_error"].get_yscale() == "log"
    assert axes["rotation_error"].get_yscale() == "log"
    for name in ("position_error", "rotation_error", "drive1", "drive2", "drive3", "drive4",
                 "internal_force"):  # forces: as differences from the median (they coincide)
        assert len(data_lines(axes[name])) == len(runs), name
    colors = [ln.get_color() for ln in data_lines(axes["position_error"])]
    assert len(set(colors)) == len(runs)
    # Reference drawn once (same reference), one path per run.
    assert len(data_lines(axes["path"])) == 1 + len(runs)
    legend_texts = [t.get_text() for t in figs["overview"].legends[0].get_texts()]
    assert legend_texts == [r.label for r in runs]
    assert "PSD Kp=5000 N/m, Ti=0.16 s, Td=0.064 s" in legend_texts
    assert "3 runs" in figs["overview"].get_suptitle()
    ctrl = axes_by_label(figs["controller"])
    assert len(data_lines(ctrl["step_time"])) == len(runs)
    assert len(data_lines(ctrl["cost"])) == 2  # GPC runs only
    assert "GPC runs only" in ctrl["cost"].get_title(loc="left")


# --- files -------------------------------------------------------------------------------------

def test_single_run_report_lists_figures_and_metrics(golden_copy):
    report = write_report([golden_copy], formats="png,svg")
    out = golden_copy / "figures"
    assert report.out == out and report.index == out / "report.md"
    for stem in ("overview", "controller"):
        assert [p.name for p in report.figures[stem]] == [f"{stem}.png", f"{stem}.svg"]
        assert (out / f"{stem}.png").stat().st_size > 10_000
    text = report.index.read_text(encoding="utf-8")
    assert text.startswith("# GPC incremental N=10 Nu=9 No=1 λu=5e-6 s/N")
    assert "![" in text and "(overview.png)" in text and "(controller.png)" in text
    assert "[SVG](overview.svg)" in text
    assert "`tracking.position_rms_mm`" in text and "(metrics.csv)" in text
    rows = read_csv(report.metrics_csv)
    assert len(rows) == 1
    assert float(rows[0]["tracking.position_rms_mm"]) == pytest.approx(
        report.runs[0].metrics["tracking"]["position_rms_mm"])


def test_the_experiment_calls_write_report_like_this(golden_copy):
    # run_experiment(..., report=True) calls exactly this on its temporary directory.
    report = write_report([golden_copy], out=golden_copy / "figures")
    assert sorted(p.name for p in (golden_copy / "figures").iterdir()) == [
        "controller.png", "metrics.csv", "overview.png", "report.md"]
    assert report.runs[0].run_id in report.index.read_text(encoding="utf-8")


def test_report_without_metrics_json_still_draws(golden_copy):
    (golden_copy / "metrics.json").unlink()
    report = write_report([golden_copy])
    assert "No metrics.json found." in report.index.read_text(encoding="utf-8")
    assert (report.out / "overview.png").exists()


def test_several_runs_get_a_side_by_side_table_and_config_differences(golden_copy, tmp_path):
    other = tmp_path / "other"
    shutil.copytree(golden_copy, other)
    report = write_report([golden_copy, other], out=tmp_path / "cmp")
    text = report.index.read_text(encoding="utf-8")
    assert text.startswith("# Comparison of 2 runs")
    header = next(line for line in text.splitlines() if line.startswith("| metric |"))
    assert header.count("(1) GPC incremental") == 1 and header.count("(2) GPC incremental") == 1
    assert "## Config differences" in text
    assert "same config" in text
    rows = read_csv(report.metrics_csv)
    assert len(rows) == 2 and rows[0]["label"] != rows[1]["label"]


# --- CLI ---------------------------------------------------------------------------------------

def test_cli_reports_the_golden_run(tmp_path):
    result = CliRunner().invoke(app, ["report", str(GOLDEN), "--out", str(tmp_path / "r"),
                                      "--format", "png,pdf"])
    assert result.exit_code == 0, result.output
    assert f"report: {tmp_path / 'r' / 'report.md'}" in result.output
    assert {p.name for p in (tmp_path / "r").iterdir()} == {
        "overview.png", "overview.pdf", "controller.png", "controller.pdf", "report.md",
        "metrics.csv"}
    assert not (GOLDEN / "figures").exists()


def test_cli_several_runs_default_to_a_stamped_reports_folder(tmp_path, golden_copy,
                                                               monkeypatch):
    other = tmp_path / "other"
    shutil.copytree(golden_copy, other)
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(app, ["report", str(golden_copy), str(other)])
    assert result.exit_code == 0, result.output
    (folder,) = (tmp_path / "reports").iterdir()
    assert len(folder.name) == len("20250101-120000")
    assert f"report: {Path('reports') / folder.name / 'report.md'}" in result.output
    assert (folder / "overview.png").exists()


@pytest.mark.parametrize("damage", ["missing", "truncated", "empty"])
def test_cli_broken_run_mcap_exits_2_with_one_line(golden_copy, damage):
    mcap = golden_copy / "run.mcap"
    if damage == "missing":
        mcap.unlink()
    elif damage == "truncated":
        mcap.write_bytes(mcap.read_bytes()[:20_000])
    else:
        mcap.write_bytes(b"")
    result = CliRunner().invoke(app, ["report", str(golden_copy)])
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("gpcbench: error: ") and "run.mcap" in lines[0]
    assert {"missing": "no such file", "truncated": "truncated", "empty": "empty"}[damage] in lines[0]
    assert "Traceback" not in result.output
    assert not (golden_copy / "figures").exists()


def test_cli_bad_arguments_exit_2(tmp_path):
    result = CliRunner().invoke(app, ["report", str(tmp_path / "nope")])
    assert result.exit_code == 2
    assert "no such run directory" in result.stderr
    result = CliRunner().invoke(app, ["report", str(GOLDEN), "--format", "gif",
                                      "--out", str(tmp_path / "x")])
    assert result.exit_code == 2
    assert "--format gif" in result.stderr


def test_run_writes_its_report_unless_told_not_to(tmp_path):
    short = ["--set", "trajectory={type: point, duration: 0.3, hold: 0.3}",
             "--set", "simulation.steady_state_window=0.1", "-q"]
    result = CliRunner().invoke(app, ["run", "--out", str(tmp_path / "a"), *short])
    assert result.exit_code == 0, result.output
    (run_dir,) = (tmp_path / "a").iterdir()
    assert (run_dir / "figures" / "report.md").exists()
    assert (run_dir / "figures" / "overview.png").exists()
    # the closing lines name the report, its figures and how to look at the run in Foxglove
    lines = result.stdout.splitlines()
    assert lines[-2] == f"report: {run_dir / 'figures' / 'report.md'} (controller.png, overview.png)"
    assert lines[-1].startswith(f"foxglove: gpcbench replay {run_dir} ")
    result = CliRunner().invoke(app, ["run", "--out", str(tmp_path / "b"), "--no-report", *short])
    assert result.exit_code == 0, result.output
    (run_dir,) = (tmp_path / "b").iterdir()
    assert not (run_dir / "figures").exists()
    assert "report:" not in result.stdout and f"gpcbench replay {run_dir}" in result.stdout


def test_long_lines_are_drawn_as_their_envelope_with_every_peak() -> None:
    from gpcbench.report.style import MAX_LINE_POINTS, _envelope

    t = np.arange(30_000) * 0.02
    y = np.sin(t) * 1e-3
    y[12_345] = 0.5  # a one-sample spike
    y[777] = np.nan
    tt, yy = _envelope(t, y)
    assert len(yy) <= MAX_LINE_POINTS + 2 and np.all(np.diff(tt) > 0)
    assert np.nanmax(yy) == 0.5 and np.nanmin(yy) == np.nanmin(y)
    short_t, short_y = _envelope(t[:100], y[:100])
    np.testing.assert_array_equal(short_t, t[:100])
    np.testing.assert_array_equal(short_y, y[:100])


# --- legibility: every text inside the figure, colours by controller family --------------------

def _family_runs(golden, n):
    """n runs of the three controller families with long, report-like labels."""
    psd_config = {**golden.config, "controller": {"type": "psd", "gain": 5000.0,
                                                  "integral_time": 0.16, "derivative_time": 0.064}}
    abs_config = {**golden.config, "controller": {**golden.config["controller"], "variant": "absolute",
                                                  "input_weight": 3e-5}}
    kinds = [("gpc-absolute", abs_config), ("gpc-incremental", golden.config), ("psd", psd_config)]
    runs = []
    for i in range(n):
        controller, config = kinds[i % 3]
        stamp = f"20261215-1435{i:02d}_paper-{controller}-with-a-rather-long-run-name_{i:08x}"
        runs.append(with_changes(golden, controller=controller, config=config, run_id=stamp,
                                 label=f"{run_label(config)} [{stamp}]",
                                 position_error=golden.position_error * (1 + i), error=golden.error * (1 + i)))
    return runs


@pytest.mark.parametrize("n", [1, 3, 8])
def test_every_text_of_every_figure_is_inside_the_figure(golden, n):
    runs = _family_runs(golden, n) if n > 1 else [with_changes(
        golden, label=golden.label + " [20261215-143530_paper-incremental-with-a-rather-long-run-name]")]
    for name, fig in build_figures(runs).items():
        assert not text_outside(fig), (name, text_outside(fig))
        if n > 1:
            legend = fig.legends[0]
            assert [t.get_text().replace("\n", " ") for t in legend.get_texts()] == [r.label for r in runs]


def test_a_controller_family_keeps_its_colour_across_reports(golden):
    three = _family_runs(golden, 3)
    four = [three[0], with_changes(three[1], run_id="extra"), three[1], three[2]]

    def colours(runs):
        ax = axes_by_label(build_figures(runs)["overview"])["position_error"]
        return {r.run_id: ln.get_color() for r, ln in zip(runs, data_lines(ax), strict=True)}

    a, b = colours(three), colours(four)
    assert a[three[0].run_id] == b[three[0].run_id]  # GPC absolute
    assert a[three[2].run_id] == b[three[2].run_id]  # PSD: the same green with 3 or 4 runs
    assert b["extra"] == a[three[1].run_id]  # the first incremental run takes the family colour
    assert len(set(b.values())) == 4  # a second incremental run gets its own shade


def test_stage_bars_are_medians_robust_to_outliers(golden):
    from gpcbench.report.controller import _stage_medians

    n = len(golden.t)
    step = np.full(n, 100.0)
    step[::10] = 8000.0  # scheduler hiccups
    stages = {"solve": np.full(n, 40.0), "predict": np.full(n, 30.0)}
    stages["solve"][::10] = 7000.0
    run = with_changes(golden, step_time_us=step, stages=stages)
    np.testing.assert_allclose(_stage_medians(run, ["predict", "solve"]), [30.0, 40.0, 30.0])


def test_the_metrics_table_bolds_only_a_real_best(golden):
    from gpcbench.report.document import _metrics_rows

    def rows_for(*metric_sets):
        runs = [with_changes(golden, metrics=m, run_id=f"r{i}") for i, m in enumerate(metric_sets)]
        return {row[0].strip("`"): row[1:] for row in _metrics_rows(runs)}

    rows = rows_for(
        {"tracking": {"position_max_mm": 0.2, "steady_state_position_mm": 7e-15, "rotation_max_mrad": 1.0},
         "timing": {"step_median_us": 90.0}, "effort": {"drive_force_rms_N": 16.5201}},
        {"tracking": {"position_max_mm": 0.8, "steady_state_position_mm": 2e-14, "rotation_max_mrad": 1.0},
         "timing": {"step_median_us": 120.0}, "effort": {"drive_force_rms_N": 16.5199}},
        {"tracking": {"position_max_mm": 0.2 * (1 + 1e-9), "steady_state_position_mm": 0.0,
                      "rotation_max_mrad": 1.0}, "timing": {"step_median_us": 100.0},
         "effort": {"drive_force_rms_N": 16.52}},
    )
    assert rows["tracking.position_max_mm"] == ["**0.2**", "0.8", "**0.2**"]  # a tie within 1e-6 is bold twice
    assert not any("**" in c for c in rows["tracking.steady_state_position_mm"])  # round-off: no winner
    assert not any("**" in c for c in rows["tracking.rotation_max_mrad"])  # all equal
    assert not any("**" in c for c in rows["timing.step_median_us"])  # machine noise, not a result
    assert rows["effort.drive_force_rms_N"] == ["16.52"] * 3  # they read the same: no best


def test_report_on_a_plan_directory_says_what_it_is(tmp_path, golden_copy):
    plan_dir = tmp_path / "20261215-000000_a-plan_12345678"
    plan_dir.mkdir()
    shutil.copy(golden_copy / "run.mcap", plan_dir / "plan.mcap")
    result = CliRunner().invoke(app, ["report", str(plan_dir)])
    assert result.exit_code == 2
    assert "a plan directory (gpcbench plan), not a run" in result.stderr
    assert str(plan_dir / "figures") in result.stderr and "trajectory: {type: planned}" in result.stderr
