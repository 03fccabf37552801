"""Gas preheater with SIMC initial gains instead of the paper's Kp = 1, Ki = 0.001.

The template backend fits a first-order or integrating model to each paired loop's held-step probe
and starts from Skogestad's SIMC PI rules; the local tuning box is then built around those gains.
Compare ``runs/gas_preheater_simc/report/report.md`` with the paper-preset run
(``examples/gas_preheater/run_design.py``). Starting closer to a good controller, this run uses a
smaller budget (35 evaluations: 15 fixed design points and 20 BO steps).

Run from the repository root::

    .venv/bin/python examples/gas_preheater/run_design_simc.py
"""

from pathlib import Path

import autoctl

HERE = Path(__file__).resolve().parent
OUT = Path("runs/gas_preheater_simc")


def main() -> None:
    result = autoctl.design(
        HERE / "gas_preheater_model.py",
        backend="template",
        out_dir=OUT,
        preset="simc",
        seed=0,
        budget=35,
    )
    print(result)
    print(result.summary_table())
    files = result.write_report()
    print(f"report: {files.markdown}")


if __name__ == "__main__":
    main()
