"""The child side of :mod:`autoctl.plant.load_probe`: execute a model file's top level, report how it went.

Run by path (``python _load_probe_child.py MODEL.py FD``), so that nothing of autoctl is imported
before the model's own imports: standard library only. An FMU (``MODEL.fmu``) is loaded and
evaluated once through :func:`autoctl.plant.fmu.probe_fmu_binary` instead: its binary is the code. One JSON object is written to the file
descriptor ``FD`` once the top level has finished (or raised); a process that ends without writing
it died inside the model file (``os._exit``, a crash of the interpreter, a signal).
"""

import json
import os
import sys
import types


def _summary(module) -> dict:
    meta = getattr(module, "MODEL_METADATA", None)
    if not isinstance(meta, dict):
        return {"metadata": None}

    def names(key):
        items = meta.get(key)
        return [str(i.get("name")) for i in items if isinstance(i, dict)] if isinstance(items, list) else []

    return {"metadata": {"name": str(meta.get("name", "")), "states": names("states"), "mvs": names("mvs"),
                         "cvs": names("cvs"), "disturbances": names("disturbances")}}


def main() -> None:
    del sys.path[0]  # this script's folder (autoctl/plant): its modules must not shadow the model's imports
    path, fd = sys.argv[1], int(sys.argv[2])
    module = types.ModuleType("autoctl_source_model_probe")
    module.__file__ = path
    try:
        if path.lower().endswith(".fmu"):
            from autoctl.plant.fmu import probe_fmu_binary

            report = {"ok": True, **probe_fmu_binary(path)}
            _report(fd, report)
        with open(path, "rb") as handle:
            code = compile(handle.read(), path, "exec")
        exec(code, module.__dict__)  # noqa: S102 - the user's own model, in a child process of its own
        report = {"ok": True, **_summary(module)}
    except SystemExit as exc:
        report = {"ok": False, "kind": "exit", "code": repr(exc.code)}
    except KeyboardInterrupt:
        report = {"ok": False, "kind": "interrupt"}
    except BaseException as exc:  # noqa: BLE001 - every way out of the model is reported by name
        report = {"ok": False, "kind": "error", "type": type(exc).__name__, "message": str(exc)[:2000]}
    _report(fd, report)


def _report(fd: int, report: dict) -> None:
    with os.fdopen(fd, "w", encoding="utf-8") as channel:
        channel.write(json.dumps(report))
    sys.stdout.flush()
    os._exit(0)  # no interpreter shutdown: a model's atexit hooks or threads cannot change the verdict


if __name__ == "__main__":
    main()
