"""The report's controller section describes a static decoupler (report/sections.py)."""

from __future__ import annotations

from types import SimpleNamespace

from autoctl.controller import ControllerSpec
from autoctl.report.document import render_markdown
from autoctl.report.sections import controller
from support.plants import two_loop_pi_spec


def _markdown(spec: dict) -> str:
    raw = ControllerSpec.model_validate(spec).model_dump(mode="json")
    evidence = SimpleNamespace(controller_spec=raw, time_unit="s", plant={}, stages=[])
    return render_markdown(controller(evidence))


def test_a_decoupled_spec_shows_its_matrix_and_rule():
    spec = two_loop_pi_spec(decoupler=[[2.25, -1.25], [-2.25, 2.25]])
    spec["decoupler"]["description"] = "D = G0^-1 diag(G0); paired relative gains outside (0.5, 2)"
    text = _markdown(spec)
    assert "**Static decoupler:**" in text and "paired relative gains outside" in text
    assert "| MV | v_y0 | v_y1 |" in text
    assert "| u0 | 2.25 | -1.25 |" in text and "| u1 | -2.25 | 2.25 |" in text


def test_a_decentralized_spec_has_no_decoupler_paragraph():
    assert "decoupler" not in _markdown(two_loop_pi_spec()).lower()
