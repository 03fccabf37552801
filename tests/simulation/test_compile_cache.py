"""The compile cache: built once per serialization, loaded after, rebuilt when the file is damaged."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from autoctl.simulation import compile_cache


def _function(gain: float) -> ca.Function:
    x = ca.SX.sym("x", 3)
    return ca.Function("loop", [x], [ca.vertcat(ca.sin(x[0]) * gain + x[1] ** 2, ca.exp(-x[2]))])


def test_built_once_then_loaded_with_the_same_numbers(tmp_path, monkeypatch):
    monkeypatch.setenv("AUTOCTL_COMPILE_CACHE", str(tmp_path))
    plain = _function(2.0)
    first = compile_cache.compiled(plain)
    objects = list(tmp_path.glob("*.so"))
    assert len(objects) == 1 and objects[0].with_suffix(".sha256").is_file()

    def no_build(*_):
        raise AssertionError("a cached function was compiled again")

    monkeypatch.setattr(compile_cache, "_build", no_build)
    again = compile_cache.compiled(_function(2.0))  # a new, equal function: the same serialization
    x = np.array([0.3, -1.2, 0.7])
    assert np.array_equal(np.asarray(first(x)), np.asarray(again(x)))
    assert np.allclose(np.asarray(again(x)), np.asarray(plain(x)), rtol=1e-15, atol=0)
    with pytest.raises(AssertionError, match="compiled again"):
        compile_cache.compiled(_function(3.0))  # another function is another key


def test_a_damaged_object_is_rebuilt_not_loaded(tmp_path, monkeypatch):
    monkeypatch.setenv("AUTOCTL_COMPILE_CACHE", str(tmp_path))
    compile_cache.compiled(_function(2.0))
    target = next(tmp_path.glob("*.so"))
    target.write_bytes(b"not an object file")
    rebuilt = compile_cache.compiled(_function(2.0))
    assert float(rebuilt(np.array([0.0, 1.0, 0.0]))[0]) == pytest.approx(1.0)
    assert target.read_bytes() != b"not an object file"


def test_off_compiles_in_a_temporary_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("AUTOCTL_COMPILE_CACHE", "off")
    assert compile_cache.cache_dir() is None
    assert float(compile_cache.compiled(_function(1.0))(np.array([0.0, 2.0, 0.0]))[0]) == pytest.approx(4.0)
