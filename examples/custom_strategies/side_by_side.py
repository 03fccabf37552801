"""A hand-written pairing strategy and the generated one, side by side, on the gas preheater.

The generated pairing comes from the template backend (probe-based RGA, run in the sandbox). The
hand-written one is a trusted class in this file: it pairs by physics (the outlet valve holds the
pressure, the heater the temperature) and reports the probed gains. Both results go through the
same validation (the gains are re-probed, the RGA recomputed); the rest of the design is the same.
Writes ``runs/side_by_side/{generated,hand_written}/``.

Run from the repository root::

    .venv/bin/python examples/custom_strategies/side_by_side.py
"""

from pathlib import Path

import autoctl
from autoctl.strategies import PairingStrategy

MODEL = Path(__file__).resolve().parents[1] / "gas_preheater" / "gas_preheater_model.py"
OUT = Path("runs/side_by_side")
OPTIONS = {"seed": 0, "budget": 25}  # a short run for each: 1 initial + 8 seed + 6 mesh + 10 BO


class PhysicalPairing(PairingStrategy):
    """Pressure on the outlet flow, temperature on the heat input: chosen by hand, evidence probed."""

    def run(self, ctx):
        probe = ctx.probe_gains()
        pairs = [{"cv": "P", "mv": "m_out"}, {"cv": "T", "mv": "Q"}]
        index = [ctx.mv_names.index(p["mv"]) for p in pairs]
        return {
            "pairs": pairs,
            "gain_matrix": probe["G_u"],
            "disturbance_gain_matrix": probe["G_d"],
            "rga": ctx.relative_gain_array(probe["G_u"]),
            "niederlinski_index": ctx.niederlinski_index(probe["G_u"], index),
            "probe": probe["settings"],
            "probe_horizon_s": probe["horizon_s"],
            "rationale": "by physics: the outlet valve sets the header pressure, the heater its temperature",
        }


def main() -> None:
    generated = autoctl.design(MODEL, backend="template", out_dir=OUT / "generated", **OPTIONS)
    hand_written = autoctl.design(MODEL, backend="template", out_dir=OUT / "hand_written",
                                  strategies=[PhysicalPairing()], **OPTIONS)
    for label, result in (("generated pairing", generated), ("hand-written pairing", hand_written)):
        attempt = result.evidence.generation_attempts[0]
        pairs = ", ".join(f"{p.cv}<->{p.mv}" for p in result.pairing.pairs)
        print(f"\n{label}: {pairs} (answered by: {attempt['backend']}; Niederlinski index "
              f"{result.pairing.niederlinski_index:.3f})")
        print(result.summary_table())


if __name__ == "__main__":
    main()
