"""Gas preheater, the paper's case: template backend, the paper's initial preset (Kp = 1, Ki = 0.001).

Shows the whole workflow from Python with the options the paper uses: RGA pairing from held-step
probes, decentralized PI with static feedforward on the inlet flow and temperature, the paper's
step-test scenario and 55 Bayesian-optimization evaluations. Writes ``runs/gas_preheater_paper/``
(evidence, evaluation log, trajectories, report). Running it again on the same folder resumes, or
replays a finished run without re-simulating the tuning.

Run from the repository root::

    .venv/bin/python examples/gas_preheater/run_design.py
"""

from pathlib import Path

import autoctl

HERE = Path(__file__).resolve().parent
OUT = Path("runs/gas_preheater_paper")


def main() -> None:
    result = autoctl.design(
        HERE / "gas_preheater_model.py",
        backend="template",
        out_dir=OUT,
        preset="paper",      # Kp = 1, Ki = 0.001 per loop, the paper's conservative start
        seed=0,              # same seed, same evaluation sequence
        budget=55,           # 1 initial + 8 seed + 6 mesh + 40 BO
    )
    print(result)
    print(result.summary_table())
    files = result.write_report()
    print(f"report: {files.markdown}")


if __name__ == "__main__":
    main()
