"""A scenario strategy that hands over a fixed scenario, so that designs compared in a benchmark share
their scenario and therefore their objective J (bench_decoupler, bench_mid_ranging, bench_cascade)."""

from __future__ import annotations

from autoctl.strategies import ScenarioStrategy


class FixedScenario(ScenarioStrategy):
    """A scenario handed over as it is (a ``Scenario``'s JSON data)."""

    def __init__(self, scenario: dict) -> None:
        self.scenario = scenario

    def run(self, ctx, pairing, controller_spec):
        return self.scenario
