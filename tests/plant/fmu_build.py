"""Build the test FMUs from the C sources in ``fmu_gas_preheater/`` (gcc and FMPy's FMI 2.0 headers)."""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent / "fmu_gas_preheater"

#: The side file of the gas-preheater FMU: the Python example's channels, ranges and normalization.
GAS_SIDE_FILE = """\
name = "gas_preheater"
description = "Gas preheater as an FMI 2.0 model-exchange FMU (autoctl test)."
time_unit = "s"
constants = { R_s = 519.653913625, V = 150.0, c_p = 2900.0, c_v = 2380.346086375 }

[[states]]
name = "m"
lower = 0.0
[[states]]
name = "T_gas"
lower = 0.0

[[mvs]]
name = "m_out"
bounds = [0.0, 300.0]
normalization = { kind = "minmax" }
[[mvs]]
name = "Q"
bounds = [-2.0e8, 2.0e8]
normalization = { kind = "minmax" }

[[cvs]]
name = "P"
nominal = 1.0e6
normalization = { kind = "nominal_centered", span = 2e5 }
[[cvs]]
name = "T"
nominal = 573.15
normalization = { kind = "nominal_centered", span = 50.0 }

[[disturbances]]
name = "m_in"
bounds = [0.0, 200.0]
normalization = { kind = "nominal_centered", span = 100.0 }
[[disturbances]]
name = "T_in"
bounds = [273.15, 313.15]
normalization = { kind = "nominal_centered", span = 20.0 }
"""


#: The model-exchange element of the test FMU's modelDescription.xml, as the file has it.
MODEL_EXCHANGE = '<ModelExchange modelIdentifier="gas_preheater" canNotUseMemoryManagementFunctions="true"/>'


def build_fmu(out_dir: Path, *, description: str | None = None, name: str = "gas_preheater",
              defines: tuple[str, ...] = (), directional_derivatives: bool = False) -> Path:
    """``out_dir/<name>.fmu``: the gas preheater compiled for this machine (linux64).

    ``directional_derivatives`` declares ``providesDirectionalDerivative`` (the binary always has
    the exact forward mode; CasADi uses it only when declared, finite differences otherwise);
    ``defines`` are C macros (``AUTOCTL_TEST_CRASH_AT_INSTANTIATE``: a binary that crashes when
    instantiated).
    """
    import fmpy

    headers = Path(fmpy.__file__).parent / "c-code"
    build = out_dir / f"{name}_build"
    binaries = build / "binaries" / "linux64"
    binaries.mkdir(parents=True, exist_ok=True)
    subprocess.run([shutil.which("gcc") or "gcc", "-std=c99", "-O2", "-fPIC", "-shared", f"-I{headers}",
                    *[f"-D{macro}" for macro in defines], "-o", str(binaries / "gas_preheater.so"), str(HERE / "gas_preheater.c")],
                   check=True, capture_output=True, text=True)
    description = description or (HERE / "modelDescription.xml").read_text()
    if directional_derivatives:
        description = description.replace(MODEL_EXCHANGE, MODEL_EXCHANGE.replace("/>", ' providesDirectionalDerivative="true"/>'))
    (build / "modelDescription.xml").write_text(description)
    fmu = out_dir / f"{name}.fmu"
    with zipfile.ZipFile(fmu, "w") as archive:
        for file in sorted(build.rglob("*")):
            if file.is_file():
                archive.write(file, file.relative_to(build).as_posix())
    return fmu
