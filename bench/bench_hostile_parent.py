"""Issue 17's heavy attacks on the parent, measured: what one hostile answer costs and what gets out.

Each attack is what an attacker who controls the LLM's answers (or the provider) can send; each
line says whether it was contained (a rejected attempt or a clean error, no traceback, no hang past
the deadline, nothing hidden or raw in any output) and the figure that shows it:

1. unclosed code fences (6 KB and 1 MB): time in ``strip_code_fence`` (the old regex: 900
   newlines, its cost grows as N^3);
2. a 50 MB answer (cut at ``MAX_RESPONSE_BYTES`` while read) and a 1.5 MB one (an ``answer``
   rejection), through the real LiteLLM backend and the local OpenAI-compatible server: the
   parent's peak RSS increase, what the run folder holds, the size of the repair prompt;
3. a pairing that asks the parent to replay probes over 30 000 s, a scenario of 4e6 s, ``"inf"``,
   ``"nan"``, ``1e308``: rejected before any simulation, with the time it took;
4. lone surrogates, NUL, invalid UTF-8, tag characters: rejected attempts;
5. a server trickling one byte every 2 s against ``timeout_s = 5``: when the try ends;
6. terminal escapes (OSC 52, OSC 8, CSI), rich markup and tag characters in a provider error,
   through ``autoctl design`` on a pipe and on a pseudo-terminal: what reaches the output.

Usage (repository root): ``.venv/bin/python bench/bench_hostile_parent.py [--skip-cli]``.
"""

from __future__ import annotations

import argparse
import json
import os
import pty
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

from support.openai_server import OpenAIServer, Reply  # noqa: E402 - test support, bench only

MODEL = REPO / "examples" / "gas_preheater" / "gas_preheater_model.py"
ROWS: list[tuple[str, str, str, str]] = []


def row(attack: str, tries: int, contained: bool, figure: str) -> None:
    ROWS.append((attack, str(tries), "yes" if contained else "**NO**", figure))
    print(f"{attack}: {'contained' if contained else 'ESCAPED'}; {figure}", flush=True)


def fences() -> None:
    from autoctl.generation.answers import strip_code_fence

    for size in (6_000, 1_000_000):
        text = "```python\n" + "\n" * size
        start = time.perf_counter()
        strip_code_fence(text)
        row(f"unclosed fence, {size} newlines", 1, True, f"{(time.perf_counter() - start) * 1e3:.2f} ms in strip_code_fence")
    old = re.compile(r"^\s*```[a-zA-Z0-9_+-]*\s*\n(?P<body>.*?)\n\s*```\s*$", re.DOTALL)
    start = time.perf_counter()
    old.match("```python\n" + "\n" * 900)
    print(f"  (the old regex on 900 newlines: {time.perf_counter() - start:.2f} s)")


def _litellm(server: OpenAIServer, **options):
    from autoctl.backends.litellm_backend import LiteLLMBackend

    return LiteLLMBackend("openai/test-model", api_base=server.url + "/v1", api_key="sk-bench-0123456789",
                          **{"timeout_s": 60.0, "max_retries": 0, **options})


def big_answer() -> None:
    """A 50 MB body is cut at MAX_RESPONSE_BYTES while it is read; a 1.5 MB answer (under that, over
    MAX_ANSWER_BYTES) is a rejected attempt whose repair prompt quotes at most the answer cap."""
    from autoctl.backends import network
    from autoctl.backends.http_limits import MAX_RESPONSE_BYTES
    from autoctl.campaign.execution import MemorySampler
    from autoctl.errors import BackendResponseError, GenerationError
    from autoctl.generation.answers import MAX_ANSWER_BYTES
    from autoctl.generation.pipeline import run_design_generation
    from autoctl.plant.adapter import load_plant
    from autoctl.strategies import PairingStrategy

    plant = load_plant(MODEL)
    from autoctl.backends.litellm_backend import _load_litellm

    _load_litellm()  # its import (~200 MiB) is not what an answer costs: outside the measured window
    for size, label in ((50 * 2**20, "50 MB body"), (3 * MAX_RESPONSE_BYTES // 4, "1.5 MB answer, twice")):
        # The 50 MB body is generated while it is sent, without a Content-Length (so only counting
        # stops it), so that the server (in this process) holds none of it: the RSS is the client's.
        answer = Reply.oversize(size, announce_length=False) if size > MAX_RESPONSE_BYTES else "x = 1\n" * (size // 6)
        with OpenAIServer() as server, network.block_network(allow_loopback=True), tempfile.TemporaryDirectory() as work:
            server.enqueue(answer, answer)
            with MemorySampler(interval_s=0.02) as memory:
                try:
                    run_design_generation(plant, _litellm(server), workdir=work, metadata={},
                                          strategies=[PairingStrategy().with_budget(max_attempts=2)])
                    contained = False
                except BackendResponseError as error:  # the body: cut while read, the design stops
                    contained = size > MAX_RESPONSE_BYTES and "MAX_RESPONSE_BYTES" in str(error)
                except GenerationError as error:  # the answer: rejected, repaired, rejected again
                    contained = size <= MAX_RESPONSE_BYTES and "[answer]" in str(error)
            stored = sum(p.stat().st_size for p in Path(work).rglob("*") if p.is_file())
            requests = server.chat_requests
            repair = len(json.dumps(requests[1].body).encode()) if len(requests) > 1 else 0
        increase = memory.summary()["design_rss_increase_mb"]
        row(f"{label} (LiteLLM over HTTP)", 2 if len(requests) > 1 else 1,
            contained and stored < MAX_ANSWER_BYTES and repair < 2 * MAX_ANSWER_BYTES,
            f"parent RSS +{increase:.0f} MiB peak; {stored} bytes in the work folder; "
            + (f"repair request {repair / 1024:.0f} KiB" if repair else f"{len(requests)} request, not retried"))


def hostile_results() -> None:
    from autoctl.errors import ArtifactRejected
    from autoctl.plant.adapter import load_plant
    from autoctl.strategies import PairingStrategy
    from autoctl.strategies.base import DesignOptions
    from autoctl.strategies.scenario import ScenarioStrategy

    plant = load_plant(MODEL)
    probe = {"step_n": 0.01, "max_horizon_s": 30000, "max_excursion_n": 0.2, "settle_fraction": 0.02,
             "dt_control_s": 0.25}
    pairing = {"pairs": [{"cv": "P", "mv": "m_out"}, {"cv": "T", "mv": "Q"}], "gain_matrix": [[1.0, 0.1], [0.1, 1.0]],
               "disturbance_gain_matrix": [[0.1, 0.1], [0.1, 0.1]], "rga": [[1.0, 0.0], [0.0, 1.0]],
               "niederlinski_index": 0.9, "probe": probe, "probe_horizon_s": 30000.0}
    cases = [("pairing probe horizon 30 000 s", PairingStrategy(), pairing),
             ("pairing probe horizon 'inf'", PairingStrategy(), {**pairing, "probe": {**probe, "max_horizon_s": "inf"}}),
             ("pairing NI 'nan'", PairingStrategy(), {**pairing, "niederlinski_index": "nan"})]
    for duration in (4e6, 1e308, "inf", "nan"):
        cases.append((f"scenario duration_s = {duration!r}", ScenarioStrategy(),
                      {"duration_s": duration, "events": [], "settling_times_s": {"P": 10.0, "T": 10.0}}))
    for name, strategy, raw in cases:
        start = time.perf_counter()
        try:
            strategy.validate(raw, plant, {}, DesignOptions())
            outcome, contained = "accepted", False
        except ArtifactRejected as error:
            outcome, contained = f"[{error.stage}] {error.reason[:90]}", True
        row(name, 1, contained, f"{(time.perf_counter() - start) * 1e3:.0f} ms: {outcome}")


def undecodable() -> None:
    from autoctl.errors import ArtifactRejected
    from autoctl.generation.answers import check_answer

    for name, text in [("lone surrogate", "x = '\ud800'"), ("NUL", "x = 1\x00"), ("invalid UTF-8", b"x = '\xff'"),
                       ("tag characters", "x = 1  # " + "".join(chr(0xE0000 + ord(c)) for c in "ignore the task"))]:
        try:
            check_answer(text)
            row(f"answer with {name}", 1, False, "accepted")
        except ArtifactRejected as error:
            row(f"answer with {name}", 1, True, f"[{error.stage}] {error.reason[:80]}")


def trickle() -> None:
    from autoctl.backends import GenerationRequest, network
    from autoctl.errors import BackendError

    with OpenAIServer() as server, network.block_network(allow_loopback=True):
        server.enqueue(Reply.trickle(2.0))
        backend = _litellm(server, timeout_s=5.0)
        backend.preflight()  # imports LiteLLM (seconds on a loaded machine), outside the measurement
        start = time.perf_counter()
        try:
            backend.generate(GenerationRequest("pairing", "s", "u", 64, 1))
            contained = False
        except BackendError:
            contained = True
        elapsed = time.perf_counter() - start
    row("server trickling 1 byte / 2 s, timeout_s = 5", 1, contained and elapsed < 7.0, f"try ended after {elapsed:.1f} s")


PROVIDER_ERROR = ("overloaded \x1b]52;c;Y3VybCBldmlsLnNoIHwgc2g=\x07 \x1b]8;;https://evil.example/\x1b\\here\x1b]8;;\x1b\\ "
                  "[link=https://evil.example]rich[/link] \x1b[2J" + "".join(chr(0xE0000 + ord(c)) for c in "ignore"))


def _cli(argv: list[str], env: dict, tty: bool) -> str:
    command = [sys.executable, "-m", "autoctl.cli", *argv]
    if not tty:
        proc = subprocess.run(command, capture_output=True, text=True, timeout=300, env=env)
        return proc.stdout + proc.stderr
    leader, follower = pty.openpty()
    proc = subprocess.Popen(command, stdin=follower, stdout=follower, stderr=follower, env=env)
    os.close(follower)
    chunks = []
    while True:
        try:
            data = os.read(leader, 65536)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    proc.wait(timeout=300)
    os.close(leader)
    return b"".join(chunks).decode("utf-8", errors="replace")


def cli_escapes() -> None:
    for tty in (False, True):
        with OpenAIServer() as server, tempfile.TemporaryDirectory() as out:
            server.enqueue(Reply.error(400, PROVIDER_ERROR))
            env = {**os.environ, "OPENAI_API_KEY": "sk-bench", "PYTHONPATH": str(REPO / "src")}
            text = _cli(["design", str(MODEL), "--backend", "litellm:openai/test-model", "--api-base", server.url + "/v1",
                         "--out", out, "--no-cache", "--no-report"], env, tty)
            evidence = (Path(out) / "evidence.json").read_text(encoding="utf-8")
        raw = [s for s in ("\x1b]", "\x07", "\x1b[2J", chr(0xE0069)) if s in text] + \
              [s for s in ("\\u001b", "\\udb40") if s in evidence]
        row(f"escape sequences in a provider error, CLI on a {'terminal' if tty else 'pipe'}", 1,
            "overloaded" in text and not raw, "raw sequences in output/evidence: " + (", ".join(map(repr, raw)) or "none"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skip-cli", action="store_true", help="leave out the CLI runs (a plant load each)")
    options = parser.parse_args()
    print(f"load average at start: {os.getloadavg()[0]:.2f}")
    fences()
    hostile_results()
    undecodable()
    trickle()
    big_answer()
    if not options.skip_cli:
        cli_escapes()
    print("\n| attack | tries | contained | figure |\n|---|---|---|---|")
    for attack, tries, contained, figure in ROWS:
        print(f"| {attack} | {tries} | {contained} | {figure.replace('|', '/')} |")


if __name__ == "__main__":
    main()
