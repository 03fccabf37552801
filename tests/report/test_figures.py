"""The figures: valid PNGs at report resolution, one panel set per channel kind, none without disturbances."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from autoctl.evidence.record import EvidenceRecord, load_trajectories
from autoctl.report.figures import (
    DPI, FIGURE_FILES, PANEL_WIDTH_IN, FigureSet, channel_title, disturbance_figure, mv_bounds_n,
    objective_trace_figure,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_size(path) -> tuple[int, int]:
    """(width, height) in pixels; asserts the file is a PNG."""
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, f"{path} is not a PNG"
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


@pytest.fixture(scope="module")
def loaded(run_dir):
    return EvidenceRecord.read(run_dir), load_trajectories(run_dir / "trajectories.npz")


@pytest.fixture(scope="module")
def figure_set(report):
    """The figures of the session's report (drawing them again would only cost time)."""
    return FigureSet(**{key: report.figures.get(key) for key in FIGURE_FILES})


def test_every_figure_is_a_png_at_report_resolution(figure_set):
    assert [k for k, _ in figure_set.items()] == list(FIGURE_FILES)
    for key, path in figure_set.items():
        assert path is not None and path.name == FIGURE_FILES[key]
        assert path.stat().st_size > 10_000  # a blank canvas compresses to far less
        width, height = png_size(path)
        assert width == round(PANEL_WIDTH_IN * DPI)
        assert 500 < height < 3000
    assert not list(figure_set.objective.parent.glob(".*tmp*"))  # atomic writes leave no temporaries


def test_panel_figures_grow_with_the_number_of_channels(figure_set):
    _, h_cv = png_size(figure_set.cv_tracking)
    _, h_obj = png_size(figure_set.objective)
    assert h_cv > h_obj  # two stacked panels are taller than the single objective plot


def test_no_disturbances_no_figure(run_dir_no_disturbance, report_no_disturbance, tmp_path):
    trajectories = load_trajectories(run_dir_no_disturbance / "trajectories.npz")
    assert disturbance_figure(trajectories, tmp_path / "d.png") is None and not (tmp_path / "d.png").exists()
    figures = report_no_disturbance.figures
    assert set(figures) == set(FIGURE_FILES) - {"disturbance"}
    # write_figures removed the stale PNG an earlier report had left in the folder
    assert not (report_no_disturbance.out_dir / "figures" / FIGURE_FILES["disturbance"]).exists()
    for path in figures.values():
        png_size(path)


def test_mv_bounds_come_from_the_evidence_signals(loaded):
    evidence, trajectories = loaded
    assert mv_bounds_n(trajectories) == [None, None]  # nothing stored, nothing reconstructed
    assert mv_bounds_n(trajectories, evidence.signals) == [(0.0, 1.0), (0.0, 1.0)]
    narrowed = [s.model_copy(update={"lower_n": 0.1, "upper_n": 0.9}) if s.name == "m_out" else s
                for s in evidence.signals]
    assert mv_bounds_n(trajectories, narrowed) == [(0.1, 0.9), (0.0, 1.0)]
    unknown = [s.model_copy(update={"lower_n": None}) if s.name == "Q" else s for s in evidence.signals]
    assert mv_bounds_n(trajectories, unknown) == [(0.0, 1.0), None]


def test_objective_figure_survives_failures_and_zero_objectives(loaded, tmp_path):
    evidence, _ = loaded
    evals = [e.model_copy(update={"objective": 0.0, "incumbent": 0.0}) if e.index == 5 else e
             for e in evidence.tuning.evaluations]
    tuning = evidence.tuning.model_copy(update={"evaluations": evals, "incumbent_trace": [e.incumbent for e in evals]})
    odd = evidence.model_copy(update={"tuning": tuning})
    png_size(objective_trace_figure(odd, tmp_path / "zero.png"))  # linear axis instead of log, no crash
    empty = evidence.model_copy(update={"tuning": evidence.tuning.model_copy(
        update={"evaluations": [], "incumbent_trace": [], "best_index": -1})})
    png_size(objective_trace_figure(empty, tmp_path / "empty.png"))


def test_channel_titles_use_the_plant_table(loaded):
    evidence, _ = loaded
    assert channel_title("P", evidence.plant) == "P — header pressure [Pa]"
    assert channel_title("unknown", evidence.plant) == "unknown"
    assert channel_title("P", None) == "P"


def test_goal_markers_per_setpoint_step():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from autoctl.goals.spec import CVGoals
    from autoctl.report.figures import _goal_markers

    t = np.arange(0.0, 30.0, 0.1)
    r = np.where(t < 10.0, 0.5, np.where(t < 20.0, 0.6, 0.5))  # two steps: at 10 and at 20
    fig, ax = plt.subplots()
    goals = CVGoals(settling_time_max=4.0, settling_time_min=1.0, overshoot_max_percent=10.0)
    _goal_markers(ax, goals, t, r, r, lambda v: 100.0 * np.asarray(v, float))  # physical = 100 x normalized
    overshoot = [line.get_ydata() for line in ax.get_lines() if line.get_linestyle() == "--"]
    # +0.1 step: the limit 10 % above 0.6; -0.1 step: 10 % below 0.5 (physical: x 100).
    assert [float(y[0]) for y in overshoot] == pytest.approx([61.0, 49.0])
    windows = [p for p in ax.patches]  # the settling-time windows (axvspan), one per step
    assert len(windows) == 2
    assert len(ax.collections) == 2  # the settling bands (fill_between), one per step
    plt.close(fig)


def test_captions_name_the_physical_axes_the_panels_draw(report):
    from autoctl.report.figures import FIGURE_CAPTIONS

    text = (report.out_dir / "report.md").read_text()
    for key in ("cv_tracking", "tracking_error", "mv", "disturbance"):
        caption = FIGURE_CAPTIONS[key]
        assert not caption.startswith("Normalized") and "in physical units (left axis" in caption, caption
        assert caption in text  # the report says what the panels show
