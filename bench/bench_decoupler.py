"""Static decoupler versus decentralized PI on strongly interacting 2x2 plants (issue 15, item 4).

For each plant, three designs through ``autoctl.design`` with the template backend and the default
(``auto``) preset, same budget and seed:

* ``decentralized``: the controller-spec strategy with ``decoupling="off"``;
* ``rule``: the default strategy, whose rule (:mod:`autoctl.analysis.decoupling`) adds
  ``D = G0^-1 diag(G0)`` where the paired relative gains are outside (0.5, 2), G(0) is well
  conditioned and the decoupled plant stays weakly interacting up to the Nyquist frequency;
* ``static D forced``: ``decoupling="always"``, the static decoupler whatever the rule says.

With a decoupler the PI gains come from the same rules, applied to the decoupled plant ``G D``.
``J`` is a mean over the scenario, so it compares only on one scenario: the generated scenario's
segment length follows each design's measured settling time (a faster design gets a shorter
scenario). The other designs are therefore tuned on the decentralized design's scenario, handed
over by a hand-written scenario strategy: same events, same horizon, same J.

    PYTHONPATH=src .venv/bin/python bench/bench_decoupler.py [--budget 30] [--plants blending_tank wood_berry
        interacting_tanks] [--out DIR]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import autoctl
from autoctl.strategies import ControllerSpecStrategy
from fixed_scenario import FixedScenario

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
PLANTS = {
    "blending_tank": EXAMPLES / "blending_tank" / "blending_tank_model.py",
    "wood_berry": EXAMPLES / "wood_berry" / "wood_berry_model.py",
    "interacting_tanks": EXAMPLES / "interacting_tanks" / "interacting_tanks_model.py",
}



def _row(label: str, result, seconds: float) -> dict:
    comparison, tuning = result.evidence.comparison, result.evidence.tuning
    robustness = result.robustness.get("optimized") if isinstance(result.robustness, dict) else None
    return {"design": label, "decoupler": result.controller_spec.decoupler is not None,
            "j0": comparison.baseline.metrics["objective"], "j": comparison.optimized.metrics["objective"],
            "n": len(tuning.evaluations), "t_block": result.scenario.t_block_s, "seconds": seconds,
            "ms": None if robustness is None else max(m.sensitivity_peak for m in robustness.loops)}


def compare(name: str, model: Path, budget: int, out: Path) -> tuple[list[dict], str]:
    rows = []
    t0 = time.perf_counter()
    base = autoctl.design(model, backend="template", out_dir=out / f"{name}_decentralized", budget=budget, seed=0,
                          resume=False, strategies=[ControllerSpecStrategy(decoupling="off")])
    rows.append(_row("decentralized", base, time.perf_counter() - t0))
    scenario = base.scenario.model_dump(mode="json")
    reason = ""
    for label, choice in (("rule", "auto"), ("static D forced", "always")):
        t0 = time.perf_counter()
        result = autoctl.design(model, backend="template", out_dir=out / f"{name}_{choice}", budget=budget, seed=0,
                                resume=False, strategies=[ControllerSpecStrategy(decoupling=choice),
                                                          FixedScenario(scenario)])
        decoupled = result.controller_spec.decoupler is not None
        rows.append(_row(f"{label}: {'decoupled' if decoupled else 'decentralized'}", result,
                         time.perf_counter() - t0))
        if choice == "auto":
            reason = (result.controller_spec.rationale.split("static decoupler: ")[-1] if decoupled else
                      _rule_reason(result))
    return rows, reason


def _rule_reason(result) -> str:
    """Why the rule kept decentralized control (asked again of the context, as the template did)."""
    from autoctl.strategies import StrategyContext

    ctx = StrategyContext.from_plant(result.plant, dt_control_s=result.engine.settings.dt_control_s)
    return ctx.static_decoupler([{"cv": p.cv, "mv": p.mv} for p in result.pairing.pairs])["reason"]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, default=30)
    parser.add_argument("--plants", nargs="+", default=["blending_tank", "wood_berry"], choices=sorted(PLANTS))
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="decoupler_"))
    out.mkdir(parents=True, exist_ok=True)
    print(f"load average {os.getloadavg()[0]:.2f}, budget {args.budget}, seed 0\n")
    print("| plant | design | J initial | J best | J best / decentralized | evaluations | T_block | Ms (best) | wall s |")
    print("|---|---|---|---|---|---|---|---|---|")
    reasons = {}
    for name in args.plants:
        rows, reasons[name] = compare(name, PLANTS[name], args.budget, out)
        ref = rows[0]["j"]
        for r in rows:
            ms = "-" if r["ms"] is None else f"{r['ms']:.2f}"
            print(f"| {name} | {r['design']} | {r['j0']:.4g} | {r['j']:.4g} | {r['j'] / ref:.2f} | {r['n']} | "
                  f"{r['t_block']:.4g} | {ms} | {r['seconds']:.0f} |")
    print()
    for name, reason in reasons.items():
        print(f"- {name}: {reason}")
    print(f"\nrun folders: {out}; load average after {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
