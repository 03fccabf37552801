"""A campaign design with a real LiteLLM backend on a Dask worker, against a local OpenAI-compatible server."""

from __future__ import annotations

import pytest

from autoctl.campaign.execution import run_campaign
from autoctl.campaign.results import read_marker, run_dir_of
from autoctl.errors import UserInputError
from autoctl.evidence.record import EvidenceRecord
from support.campaigns import small_campaign
from support.modules import template_module_text

TASKS = ("pairing", "controller_spec", "scenario")


def test_an_api_key_in_the_spec_is_refused(tmp_path):
    with pytest.raises(UserInputError) as info:
        small_campaign(tmp_path, design_options={"backend_options": {"api_key": "sk-secret"}})
    assert "api_key_env" in info.value.problem


@pytest.mark.slow
@pytest.mark.allow_network
def test_llm_requests_go_from_the_worker_through_the_campaign_limits(tmp_path, openai_server, monkeypatch):
    from distributed import Client, LocalCluster

    monkeypatch.setenv("AUTOCTL_TEST_LLM_KEY", "sk-test-campaign")  # the worker inherits it; no file holds it
    openai_server.enqueue(*(template_module_text("quadruple_tank", task) for task in TASKS))
    campaign = small_campaign(
        tmp_path / "llm", presets=["paper"], seeds=[0], backends=["litellm:openai/test-model"],
        design_options={"n_mesh": 2, "backend_options": {"api_base": openai_server.url + "/v1",
                                                         "api_key_env": "AUTOCTL_TEST_LLM_KEY"}},
        llm={"max_concurrent": 1, "requests_per_minute": 120})
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0",
                      host="127.0.0.1") as cluster, Client(cluster):
        run = run_campaign(campaign, scheduler=cluster.scheduler_address, write_report=False)
    assert [r["status"] for r in run.rows] == ["completed"], run.rows
    (task,) = campaign.expand()
    requests = openai_server.chat_requests
    assert len(requests) == 3 and openai_server.pending == 0
    assert all(r.headers.get("authorization") == "Bearer sk-test-campaign" for r in requests)
    evidence = EvidenceRecord.read(run_dir_of(campaign.out_dir, task))
    assert [a["backend"] for a in evidence.generation_attempts] == ["litellm:openai/test-model"] * 3
    assert read_marker(run_dir_of(campaign.out_dir, task))["worker"].split(":")[-1] != str(__import__("os").getpid())
    assert "sk-test-campaign" not in (campaign.out_dir / "campaign.json").read_text()
