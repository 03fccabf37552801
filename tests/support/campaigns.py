"""Small campaigns for the campaign tests: the quadruple tank (fast) with short budgets."""

from __future__ import annotations

from autoctl.campaign.spec import Campaign
from support.plants import QUADRUPLE_TANK

#: 1 initial + 8 seed + 2 mesh + 2 BO for two PI loops (four gains): a design takes a few seconds.
SHORT_OPTIONS = {"n_mesh": 2}
SHORT_BUDGET = 13


def small_campaign(out, **overrides) -> Campaign:
    """Quadruple tank x {paper, simc} x seeds {0, 1}: four designs into ``out``."""
    fields = {"name": "test", "out": str(out), "plants": [str(QUADRUPLE_TANK)], "presets": ["paper", "simc"],
              "seeds": [0, 1], "budgets": [SHORT_BUDGET], "design_options": dict(SHORT_OPTIONS)}
    fields.update(overrides)
    return Campaign(**fields)
