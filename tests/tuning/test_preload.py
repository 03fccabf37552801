"""The design's imports before generation: collector paused meanwhile, heap frozen after, thawed at the end."""

import gc
import sys

import pytest

from autoctl.tuning import preload


@pytest.fixture
def probe_module(tmp_path, monkeypatch):
    """A module whose import records whether the cyclic collector was running."""
    name = "autoctl_preload_probe"
    (tmp_path / f"{name}.py").write_text("import gc\nCOLLECTOR_ENABLED = gc.isenabled()\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield name
    sys.modules.pop(name, None)
    preload.release_frozen()


def test_imports_with_the_collector_paused_then_freezes_and_thaws(probe_module):
    assert gc.isenabled() and gc.get_freeze_count() == 0
    preload.import_while_waiting((probe_module,))
    assert sys.modules[probe_module].COLLECTOR_ENABLED is False
    assert gc.isenabled()  # restored
    assert gc.get_freeze_count() > 0
    preload.release_frozen()
    assert gc.get_freeze_count() == 0


def test_leaves_a_freeze_it_did_not_make(probe_module):
    gc.freeze()
    try:
        frozen = gc.get_freeze_count()
        preload.import_while_waiting((probe_module,))
        preload.release_frozen()
        assert gc.get_freeze_count() == frozen
    finally:
        gc.unfreeze()


def test_a_missing_module_is_left_to_its_user(probe_module):
    preload.import_while_waiting(("autoctl_no_such_module_anywhere", probe_module))
    assert "autoctl_no_such_module_anywhere" not in sys.modules
    assert gc.isenabled()


def test_design_modules_cover_the_tuner_and_the_analysis():
    assert set(preload.MODULES) <= set(preload.DESIGN_MODULES)
    assert {"scipy.stats", "control"} <= set(preload.DESIGN_MODULES)
