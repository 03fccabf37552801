#!/usr/bin/env bash
# Create .venv in the repository and install autoctl with its test extras.
# torch is installed first, pinned to the CPU build this machine carries (a plain `torch`
# would pull a multi-GB CUDA build). Re-running is cheap: it skips the install when nothing changed.
set -euo pipefail
cd "$(dirname "$0")/.."
# The sandbox for generated code needs bubblewrap (docs/threat-model.md); without it an LLM
# backend refuses to run generated code. Install it where we can (root with apt).
if ! command -v bwrap >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        (apt-get install -y --no-install-recommends bubblewrap >/dev/null 2>&1 \
            || { apt-get update >/dev/null 2>&1 && apt-get install -y --no-install-recommends bubblewrap >/dev/null 2>&1; }) \
            || echo "bootstrap: could not install bubblewrap; the sandbox will run degraded (docs/threat-model.md)" >&2
    else
        echo "bootstrap: bubblewrap (bwrap) is missing; install it for full sandbox isolation (docs/threat-model.md)" >&2
    fi
fi
PYTHON="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
    "$PYTHON" -m venv .venv
fi
stamp=".venv/.autoctl-installed"
want="$(sha256sum pyproject.toml | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    .venv/bin/python -m pip install --quiet --upgrade pip
    .venv/bin/python -m pip install --quiet "torch==2.13.0"
    .venv/bin/python -m pip install --quiet -e ".[dev]"
    echo "$want" > "$stamp"
fi
