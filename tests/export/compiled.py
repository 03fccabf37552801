"""Compile a C export with the system compiler and call its step through ctypes."""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from pathlib import Path

import numpy as np

#: IEEE arithmetic as written: no fused multiply-add contraction, no fast-math reassociation.
CFLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-fPIC"]


def compile_export(export, build_dir: Path) -> Path:
    """A shared library of the export; the wrapper must compile warning-free under -Wall -Wextra -pedantic."""
    gcc = shutil.which("gcc")
    assert gcc, "gcc is needed for the C export tests"
    build_dir.mkdir(parents=True, exist_ok=True)
    wrapper_obj, law_obj = build_dir / "wrapper.o", build_dir / "law.o"
    subprocess.run([gcc, *CFLAGS, "-Wall", "-Wextra", "-pedantic", "-Werror", "-c", str(export.source), "-o",
                    str(wrapper_obj)], check=True, capture_output=True, text=True)
    subprocess.run([gcc, *CFLAGS, "-c", str(export.law_source), "-o", str(law_obj)], check=True, capture_output=True,
                   text=True)
    library = build_dir / f"lib{export.name}.so"
    subprocess.run([gcc, "-shared", "-o", str(library), str(wrapper_obj), str(law_obj), "-lm"], check=True,
                   capture_output=True, text=True)
    return library


class CompiledController:
    """``step(y, r, d) -> u`` of a compiled C export (the state lives in a buffer this object owns)."""

    def __init__(self, library: Path, name: str, n_u: int) -> None:
        self.lib = ctypes.CDLL(str(library))
        self.n_u = n_u
        size = getattr(self.lib, f"{name}_state_size")
        size.restype = ctypes.c_ulong
        self.state = ctypes.create_string_buffer(size())
        self._init = getattr(self.lib, f"{name}_init")
        self._step = getattr(self.lib, f"{name}_step")
        self._step.restype = ctypes.c_int
        self.u = np.zeros(n_u)
        self.u_cmd = np.zeros(n_u)
        self.reset()

    def reset(self) -> None:
        self._init(self.state)

    def step(self, y, r, d) -> np.ndarray:
        ptr = ctypes.POINTER(ctypes.c_double)

        def arg(v):
            return np.ascontiguousarray(v, dtype=float)

        y, r, d = arg(y), arg(r), arg(d)
        code = self._step(self.state, y.ctypes.data_as(ptr), r.ctypes.data_as(ptr), d.ctypes.data_as(ptr),
                          self.u.ctypes.data_as(ptr), self.u_cmd.ctypes.data_as(ptr))
        if code != 0:
            raise RuntimeError(f"step returned {code}")
        return self.u.copy()


def undefined_symbols(library: Path) -> set[str]:
    """Symbols the library needs from elsewhere (weak loader hooks left out)."""
    out = subprocess.run(["nm", "-u", "--format=posix", str(library)], check=True, capture_output=True, text=True).stdout
    return {line.split()[0].split("@")[0] for line in out.splitlines() if line.split() and line.split()[1] == "U"}
