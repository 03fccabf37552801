"""save_trajectories / load_trajectories: a standard, deflated .npz that reads back exactly."""

from __future__ import annotations

import zipfile

import numpy as np

from autoctl.evidence.record import TRAJECTORY_FIELDS, load_trajectories, save_trajectories
from autoctl.simulation.result import SimulationResult


def _run(seed: int) -> SimulationResult:
    rng = np.random.default_rng(seed)
    n = 2000
    t = np.arange(n) * 0.5
    smooth = np.cumsum(rng.normal(size=(n, 2)), axis=0) * 1e-3  # like a trajectory: neighbours close
    return SimulationResult(
        t=t, state_names=("x1", "x2"), cv_names=("P", "T"), mv_names=("m", "Q"), disturbance_names=("d",),
        x=smooth, x_physical=smooth * 3.0, y_n=smooth, r_n=np.zeros((n, 2)), u_n=smooth[:, ::-1],
        u_cmd_n=smooth[:, ::-1], d_n=np.ones((n, 1)), y=smooth * 2e5, r=np.zeros((n, 2)), u=smooth * 4e8,
        d=np.ones((n, 1)) * 7.0, x_final=smooth[-1], u_lower_n=np.zeros(2), u_upper_n=np.ones(2), dt_control_s=0.5,
    )


def test_trajectories_round_trip_bit_for_bit_from_a_deflated_standard_npz(tmp_path):
    runs = {"baseline": _run(0), "optimized": _run(1)}
    path = save_trajectories(tmp_path / "trajectories.npz", runs)
    with zipfile.ZipFile(path) as zf:
        members = zf.infolist()
        assert {m.compress_type for m in members} == {zipfile.ZIP_DEFLATED}
        assert sum(m.compress_size for m in members) < sum(m.file_size for m in members)
    with np.load(path, allow_pickle=False) as plain:  # what any numpy reader sees
        assert set(plain.files) == {f"{label}__{f}" for label in runs for f in (*TRAJECTORY_FIELDS, "names")}
    loaded = load_trajectories(path)
    for label, result in runs.items():
        for field in TRAJECTORY_FIELDS:
            np.testing.assert_array_equal(loaded[label][field], np.asarray(getattr(result, field)))
        assert loaded[label]["names"]["cv"] == ["P", "T"]
    assert not list(tmp_path.glob(".*tmp*"))  # written atomically
