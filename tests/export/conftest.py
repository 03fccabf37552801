"""One short gas-preheater design shared by the export tests (PI loops, feedforward, clamping)."""

from __future__ import annotations

import pytest

import autoctl
from support.plants import GAS_PREHEATER


@pytest.fixture(scope="session")
def gas_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("export_gas_run")
    return autoctl.design(GAS_PREHEATER, backend="template", out_dir=out, cache_dir=out / "cache", seed=0,
                          budget=10, n_mesh=0)
