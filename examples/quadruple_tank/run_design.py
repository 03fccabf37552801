"""Quadruple tank (Johansson 2000, minimum-phase setting): a 2x2 with strong interaction, no disturbances.

Shows a second plant through the same workflow: the template backend pairs the levels with the
pumps by RGA (the probed relative gains and the Niederlinski index are in the evidence), builds a
PI controller without feedforward (the plant has no measured disturbances) and a set-point-only
step-test scenario, then tunes the four gains. Writes ``runs/quadruple_tank/``.

Run from the repository root::

    .venv/bin/python examples/quadruple_tank/run_design.py
"""

from pathlib import Path

import autoctl

HERE = Path(__file__).resolve().parent
OUT = Path("runs/quadruple_tank")


def main() -> None:
    plant = autoctl.load_plant(HERE / "quadruple_tank_model.py")
    result = autoctl.design(plant, backend="template", out_dir=OUT, preset="paper", seed=0, budget=40)
    print(result)
    pairing = result.pairing
    print("pairing:", ", ".join(f"{p.cv}<->{p.mv}" for p in pairing.pairs),
          f"(Niederlinski index {pairing.niederlinski_index:.3f})")
    print("RGA:", [[round(v, 3) for v in row] for row in pairing.rga])
    print(result.summary_table())
    files = result.write_report()
    print(f"report: {files.markdown}")


if __name__ == "__main__":
    main()
