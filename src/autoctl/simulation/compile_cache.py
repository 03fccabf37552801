"""Compiled closed loops kept on disk, keyed by the CasADi function's serialization.

A design compiles its closed loop (the scenario unrolled over the horizon) to machine code: a few
seconds of gcc per function. The same plant, controller structure and scenario give the same CasADi
function -- the same serialization -- in a rerun, a resumed run or every design of a campaign, so
the shared object built once is loaded again instead of recompiled.

How a function is built: CasADi's code generator writes the C source (``Function.generate``) and the
system C compiler builds it with ``-O2 -fPIC -shared``, as CasADi's own ``jit`` with the ``shell``
compiler does; the result is loaded with :func:`casadi.external`. The key is the SHA-256 of the
serialization, the CasADi version and the flags; beside each ``<key>.so`` a ``<key>.sha256`` holds
the object's own hash, checked before loading, so a truncated or swapped file is rebuilt, never
loaded. Files are written under a temporary name and renamed, so concurrent designs never see half
a file.

Where: ``$AUTOCTL_COMPILE_CACHE``, else ``$XDG_CACHE_HOME/autoctl/compiled`` (``~/.cache/...``);
``AUTOCTL_COMPILE_CACHE=off`` turns the cache off (every design compiles in a temporary folder).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

__all__ = ["cache_dir", "compiled"]

FLAGS = ("-O2", "-fPIC", "-shared")


def cache_dir() -> Path | None:
    """The cache folder (created, private to the user), or None when the cache is off."""
    setting = os.environ.get("AUTOCTL_COMPILE_CACHE")
    if setting is not None and setting.strip().lower() in ("off", "0", "false", "none", ""):
        return None
    if setting:
        path = Path(setting)
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
        path = base / "autoctl" / "compiled"
    try:
        path.mkdir(parents=True, exist_ok=True, mode=0o700)
    except OSError:
        return None  # an unwritable home: compile in a temporary folder instead
    return path


def _key(fn: ca.Function, material: bytes | None) -> str:
    h = hashlib.sha256()
    h.update(ca.__version__.encode())
    h.update(" ".join(FLAGS).encode())
    h.update(fn.name().encode())
    h.update(fn.serialize().encode() if material is None else material)
    return h.hexdigest()


def _file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _build(fn: ca.Function, target: Path) -> None:
    """Generate ``fn``'s C code and compile it to ``target`` (written atomically, with its hash beside it)."""
    with tempfile.TemporaryDirectory(prefix="autoctl-cc-") as work:
        generator = ca.CodeGenerator(f"{fn.name()}.c", {"with_header": False})
        generator.add(fn)
        generator.generate(work + os.sep)  # written into the temporary folder, not the working directory
        source = Path(work) / f"{fn.name()}.c"
        built = Path(work) / "out.so"
        compiler = os.environ.get("CC", "gcc")
        proc = subprocess.run([compiler, *FLAGS, str(source), "-o", str(built), "-lm"], capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"{compiler} could not compile {fn.name()}: {proc.stderr[-2000:]}")
        partial = target.with_name(f"{target.name}.{os.getpid()}.tmp")
        shutil.copyfile(built, partial)
        digest = _file_sha256(partial)
        os.replace(partial, target)
        sums = target.with_suffix(".sha256")
        sums_partial = sums.with_name(f"{sums.name}.{os.getpid()}.tmp")
        sums_partial.write_text(digest)
        os.replace(sums_partial, sums)


def compiled(fn: ca.Function, key_material: bytes | None = None) -> ca.Function:
    """``fn`` compiled to machine code: loaded from the cache when built before, else built (and kept).

    ``key_material``: bytes that determine ``fn`` completely, when they are far cheaper than its
    serialization (a long horizon's function serializes to hundreds of MB); default the serialization.
    """
    folder = cache_dir()
    if folder is None:
        with tempfile.TemporaryDirectory(prefix="autoctl-cc-") as work:
            target = Path(work) / f"{fn.name()}.so"
            _build(fn, target)
            return ca.external(fn.name(), str(target))  # dlopen keeps the object mapped after the unlink
    target = folder / f"{_key(fn, key_material)}.so"
    sums = target.with_suffix(".sha256")
    try:
        intact = target.is_file() and sums.read_text().strip() == _file_sha256(target)
    except OSError:
        intact = False
    if not intact:
        _build(fn, target)
    return ca.external(fn.name(), str(target))
