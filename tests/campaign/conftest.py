"""The serial reference run that the distributed and interrupted runs are compared against."""

from __future__ import annotations

import pytest

from support.campaigns import small_campaign


@pytest.fixture(scope="session")
def serial_reference(tmp_path_factory):
    """The small campaign run serially in this process: the evidence every other run must equal."""
    from autoctl.campaign.execution import run_campaign

    campaign = small_campaign(tmp_path_factory.mktemp("serial_reference"))
    run = run_campaign(campaign, scheduler="serial", write_report=False)
    assert [r["status"] for r in run.rows] == ["completed"] * 4
    return campaign
