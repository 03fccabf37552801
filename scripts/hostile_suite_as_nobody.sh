#!/usr/bin/env bash
# Run the hostile suite (tiers 1 and 2 and the end-to-end test) as the unprivileged user `nobody`,
# for the non-root counts in docs/threat-model.md. Needs root (to switch user). When the
# interpreter lives under a root-only folder (a pyenv in /root), a private mount namespace covers
# that folder with a tmpfs holding only the interpreter's tree, as the sandbox itself does.
set -euo pipefail
cd "$(dirname "$0")/.."
[ "$(id -u)" = 0 ] || { echo "run as root: it switches to nobody itself" >&2; exit 2; }
python_home="$(.venv/bin/python -c 'import sys; print(sys.base_prefix)')"
tests=(tests/generation/test_os_isolation.py tests/generation/test_hostile_modules.py tests/generation/test_hostile_end_to_end.py)
exec unshare --mount --propagation private bash -c '
    set -euo pipefail
    home="$1"; shift
    closed=""
    dir="$home"
    while [ "$dir" != "/" ]; do
        if [ "$(( $(stat -c %a "$dir") % 10 & 1 ))" = 0 ]; then closed="$dir"; fi
        dir="$(dirname "$dir")"
    done
    if [ -n "$closed" ]; then
        stage="$(mktemp -d)"
        mount --bind "$home" "$stage"
        mount -t tmpfs -o mode=0755,size=64k tmpfs "$closed"
        mkdir -p "$home"
        mount --bind "$stage" "$home"
        mount -o remount,bind,ro "$home"
    fi
    cd "$(pwd)"
    exec setpriv --reuid 65534 --regid 65534 --clear-groups --inh-caps=-all \
        env HOME=/tmp PYTHONDONTWRITEBYTECODE=1 .venv/bin/python -m pytest -q -p no:cacheprovider "$@"
' bash "$python_home" "${tests[@]}" "$@"
