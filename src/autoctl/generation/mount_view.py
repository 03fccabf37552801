"""What the sandbox child sees of the host's files: only what its interpreter needs, read-only.

Derived from this interpreter and what the worker loads, never from paths of one machine:

* **import roots** (:func:`import_roots`): the folders ``python -I`` imports from: the standard
  library (``sysconfig``'s ``stdlib``/``platstdlib``, with ``lib-dynload``), every site-packages
  folder and the folders their ``.pth`` files add (an editable install's ``src``). Not the whole
  prefix when it is a shared one such as ``/usr``;
* **interpreter files** (:func:`interpreter_files`): the executable and every symbolic link on
  the way to it (a venv's ``bin/python`` -> ``python3.11`` -> the base interpreter), and a venv's
  ``pyvenv.cfg``;
* **shared libraries** (:func:`system_files`): outside the import roots, every library the
  dynamic loader opens for the interpreter and for each extension module in the import roots
  (their ``DT_NEEDED`` entries, resolved through the loader's cache as the loader does, then
  theirs), plus every file a probe interpreter has mapped after importing the worker (the
  loader, ``libpython``, the locale and ``gconv`` data ``LC_ALL=C.UTF-8`` reads). Each is bound
  as a file, with the symbolic links the loader follows to reach it.

Nothing else of ``/usr``, ``/etc`` (bar ``ld.so.cache``), the home folders or other runs exists
in the child (``tests/generation/test_os_isolation.py`` lists what it can read). A library that a
module loads only through ``dlopen`` of a name nobody declares (no ``DT_NEEDED``) and that the
probe did not load is not in the view: it fails to load, naming the library, in the child.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
from functools import lru_cache

__all__ = ["bound_paths", "import_roots", "interpreter_files", "system_files", "view_arguments"]

_PROBE = r"""
import json, sys
import autoctl.generation._sandbox_worker, autoctl.strategies.context
paths = []
with open("/proc/self/maps") as maps:
    for line in maps:
        fields = line.split(None, 5)
        if len(fields) == 6 and fields[5].startswith("/"):
            paths.append(fields[5].strip())
sys.stdout.write(json.dumps(sorted(set(paths))))
"""


def _inside(path: str, roots: tuple[str, ...]) -> bool:
    return any(path == root or path.startswith(root + "/") for root in roots)


@lru_cache(maxsize=1)
def import_roots() -> tuple[str, ...]:
    """Folders the isolated interpreter imports from: its stdlib, site-packages and their ``.pth`` paths.

    That is what ``python -I`` puts on ``sys.path`` (an editable install's ``src`` comes from a
    ``.pth`` file), computed without starting an interpreter; the parent's own ``sys.path``
    extras (a test runner's folders, the cwd) are deliberately not included.
    """
    import site
    import sysconfig

    paths = sysconfig.get_paths()
    candidates = [paths[key] for key in ("stdlib", "platstdlib", "purelib", "platlib") if key in paths]
    for packages in site.getsitepackages():
        candidates.append(packages)
        try:
            names = sorted(name for name in os.listdir(packages) if name.endswith(".pth"))
        except OSError:
            continue
        for name in names:
            try:
                with open(os.path.join(packages, name), encoding="utf-8") as file:
                    lines = [line.strip() for line in file]
            except (OSError, UnicodeDecodeError):
                continue
            candidates += [os.path.join(packages, line) for line in lines
                           if line and not line.startswith(("#", "import ", "import\t"))]
    roots: list[str] = []
    for path in candidates:
        for variant in (os.path.abspath(path), os.path.realpath(path)):
            if os.path.isdir(variant) and variant.count("/") > 1:  # never "/" or a top-level folder
                roots.append(variant)
    roots.sort(key=len)
    minimal: list[str] = []
    for path in roots:
        if not _inside(path, tuple(minimal)):
            minimal.append(path)
    return tuple(minimal)


def _links_and_file(path: str) -> tuple[list[tuple[str, str]], str]:
    """Every symbolic link met while resolving ``path`` (link, its text), and the real path."""
    links: list[tuple[str, str]] = []
    current = os.path.abspath(path)
    for _ in range(40):  # the kernel's own bound on links followed
        parts = current.split("/")
        for depth in range(2, len(parts) + 1):
            prefix = "/".join(parts[:depth])
            if os.path.islink(prefix):
                text = os.readlink(prefix)
                links.append((prefix, text))
                rest = "/".join(parts[depth:])
                current = os.path.normpath(os.path.join(os.path.dirname(prefix), text, rest))
                break
        else:
            return links, current
    return links, current


def interpreter() -> str:
    """The interpreter the worker runs, as an absolute path without ``..`` (``sys.executable`` holds one
    where Python was started as ``../.venv/bin/python``; the sandbox binds only the paths it names, so a
    ``..`` through a folder it does not bind would leave the worker nothing to execute)."""
    return os.path.abspath(sys.executable)


@lru_cache(maxsize=1)
def interpreter_files() -> tuple[str, ...]:
    """The executable (and a venv's ``pyvenv.cfg``) the child interpreter starts from, as paths."""
    files = [interpreter()]
    config = os.path.join(sys.prefix, "pyvenv.cfg")
    if os.path.isfile(config):
        files.append(config)
    return tuple(files)


# --- shared libraries ----------------------------------------------------------------------------

_PT_LOAD, _PT_DYNAMIC, _PT_INTERP = 1, 2, 3
_DT_NEEDED, _DT_STRTAB = 1, 5


def _elf_dependencies(path: str) -> tuple[list[str], str | None]:
    """``DT_NEEDED`` names and ``PT_INTERP`` of a 64-bit little-endian ELF file ([], None otherwise)."""
    try:
        with open(path, "rb") as file:
            header = file.read(64)
            if len(header) < 64 or header[:4] != b"\x7fELF" or header[4] != 2 or header[5] != 1:
                return [], None
            phoff, = struct.unpack_from("<Q", header, 32)
            phentsize, phnum = struct.unpack_from("<HH", header, 54)
            file.seek(phoff)
            table = file.read(phentsize * phnum)
            loads, dynamic, interp = [], None, None
            for i in range(phnum):
                kind, _, offset, vaddr, _, filesz, _, _ = struct.unpack_from("<IIQQQQQQ", table, i * phentsize)
                if kind == _PT_LOAD:
                    loads.append((vaddr, offset, filesz))
                elif kind == _PT_DYNAMIC:
                    dynamic = (offset, filesz)
                elif kind == _PT_INTERP:
                    file.seek(offset)
                    interp = file.read(filesz).split(b"\0", 1)[0].decode("utf-8", "replace")
            if dynamic is None:
                return [], interp
            file.seek(dynamic[0])
            entries = file.read(dynamic[1])
            needed, strtab = [], None
            for i in range(0, len(entries) - 15, 16):
                tag, value = struct.unpack_from("<qQ", entries, i)
                if tag == 0:
                    break
                if tag == _DT_NEEDED:
                    needed.append(value)
                elif tag == _DT_STRTAB:
                    strtab = next((value - vaddr + offset for vaddr, offset, size in loads
                                   if vaddr <= value < vaddr + size), None)
            names = []
            for name_offset in needed if strtab is not None else []:
                file.seek(strtab + name_offset)
                names.append(file.read(256).split(b"\0", 1)[0].decode("utf-8", "replace"))
            return names, interp
    except (OSError, struct.error):
        return [], None


@lru_cache(maxsize=1)
def _loader_cache() -> dict[str, str]:
    """Library name -> the path the dynamic loader opens for it (``ldconfig -p``, this machine's ABI)."""
    import platform

    wanted = "x86-64" if platform.machine() == "x86_64" else platform.machine().replace("_", "-")
    found: dict[str, str] = {}
    for ldconfig in ("/sbin/ldconfig", "/usr/sbin/ldconfig", "/usr/bin/ldconfig"):
        if os.access(ldconfig, os.X_OK):
            try:
                text = subprocess.run([ldconfig, "-p"], capture_output=True, text=True, timeout=10).stdout
            except (OSError, subprocess.SubprocessError):
                continue
            for line in text.splitlines():
                name, _, rest = line.strip().partition(" (")
                abi, _, path = rest.partition(") => ")
                if path and name not in found and (wanted in abi or "," not in abi):
                    found[name] = path
            break
    return found


def _probe_mapped_files() -> list[str]:
    """Every file an interpreter maps after importing the worker (libraries, locale data)."""
    env = {"PATH": "/usr/bin:/bin", "LANG": "C.UTF-8", "LC_ALL": "C.UTF-8", "OMP_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "LITELLM_LOCAL_MODEL_COST_MAP": "True"}
    try:
        result = subprocess.run([sys.executable, "-I", "-c", _PROBE], capture_output=True, text=True, timeout=120,
                                env=env)
        paths = json.loads(result.stdout) if result.returncode == 0 else []
    except (OSError, subprocess.SubprocessError, ValueError):
        paths = []
    return [p for p in paths if isinstance(p, str) and os.path.isfile(p)]


@lru_cache(maxsize=1)
def system_files() -> tuple[str, ...]:
    """Files outside the import roots the child needs (shared libraries, loader, locale), as opened."""
    roots = import_roots()
    cache = _loader_cache()
    wanted: list[str] = []
    queue = [os.path.realpath(sys.executable)]
    for root in roots:
        for folder, _, names in os.walk(root):
            queue += [os.path.join(folder, n) for n in names if n.endswith(".so") or ".so." in n]
    queue += _probe_mapped_files()
    seen: set[str] = set()
    while queue:
        path = queue.pop()
        if path in seen:
            continue
        seen.add(path)
        if not _inside(os.path.realpath(path), roots) and not _inside(path, roots):
            wanted.append(path)
        names, interp = _elf_dependencies(path)
        if interp:
            queue.append(interp)
        for name in names:
            if "/" in name:
                queue.append(name)
            elif name in cache:
                queue.append(cache[name])
            # a name found next to the module (RPATH $ORIGIN) lies inside the roots: bound already
    return tuple(sorted(set(wanted)))


#: Bumped when the derivation changes, so that no view derived by an older rule is reused.
_VIEW_FORMAT = 1


def _cache_file() -> str | None:
    """Where the derived view is kept between processes (deriving it walks every site-packages).

    ``$AUTOCTL_SANDBOX_VIEW_CACHE`` (a folder, or ``off``), else ``$XDG_CACHE_HOME/autoctl/sandbox-view``
    (``~/.cache/...``). The name is a hash of what the view is derived from: the interpreter, the
    import roots and their modification times, the loader's cache, this rule's version.
    """
    import hashlib

    setting = os.environ.get("AUTOCTL_SANDBOX_VIEW_CACHE")
    if setting == "off":
        return None
    base = setting or os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "autoctl",
                                   "sandbox-view")
    stamps = []
    for path in (*import_roots(), "/etc/ld.so.cache", os.path.realpath(sys.executable)):
        try:
            stamps.append((path, os.stat(path).st_mtime_ns))
        except OSError:
            stamps.append((path, None))
    key = json.dumps([_VIEW_FORMAT, sys.executable, sys.version, stamps])
    return os.path.join(base, hashlib.sha256(key.encode()).hexdigest()[:32] + ".json")


def _cached_view() -> tuple[tuple[str, ...], tuple[str, ...], tuple[tuple[str, str], ...]] | None:
    path = _cache_file()
    try:
        with open(path, encoding="utf-8") as file:  # type: ignore[arg-type]
            data = json.load(file)
        files, links = tuple(data["files"]), tuple((str(a), str(b)) for a, b in data["links"])
    except (TypeError, OSError, ValueError, KeyError):
        return None
    if not all(isinstance(f, str) and os.path.isfile(f) for f in files):
        return None  # something was removed since: derive again
    return files, import_roots(), links


def _store_view(files: tuple[str, ...], links: tuple[tuple[str, str], ...]) -> None:
    path = _cache_file()
    if path is None:
        return
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        temporary = f"{path}.{os.getpid()}.tmp"
        with open(temporary, "w", encoding="utf-8") as file:
            json.dump({"files": list(files), "links": [list(link) for link in links]}, file)
        os.replace(temporary, path)
    except OSError:
        pass  # a read-only home: derive again next time


@lru_cache(maxsize=1)
def _view() -> tuple[tuple[str, ...], tuple[str, ...], tuple[tuple[str, str], ...]]:
    """(real files, import roots, symbolic links with their text) of the child's view."""
    cached = _cached_view()
    if cached is not None:
        return cached
    roots = import_roots()
    links: dict[str, str] = {}
    files: dict[str, None] = {}
    for path in (*interpreter_files(), *system_files()):
        chain, real = _links_and_file(path)
        for link, text in chain:
            if not _inside(link, roots):
                links.setdefault(link, text)
        if not _inside(real, roots) and os.path.isfile(real):
            files.setdefault(real)
    view = tuple(files), roots, tuple((link, text) for link, text in links.items() if link not in files)
    _store_view(view[0], view[2])
    return view


def bound_paths() -> tuple[str, ...]:
    """Every file and folder bound into the child (read-only), as the host names them."""
    files, roots, _ = _view()
    return (*files, *roots)


def view_arguments() -> list[str]:
    """bubblewrap arguments binding the interpreter, its import roots and its libraries read-only."""
    files, roots, links = _view()
    argv: list[str] = []
    for real in (*files, *roots):
        argv += ["--ro-bind", real, real]
    for link, text in links:
        argv += ["--symlink", text, link]
    return argv
