"""Credentials of a provider: held so they never print, and recognised in the environment.

A key given to a backend is wrapped in :class:`Secret` (its ``repr``/``str`` show ``'***'``, it
refuses to pickle); environment variables that look like credentials (:func:`is_secret_variable`)
are scrubbed from every message the backend writes, and kept from campaign workers
(:mod:`autoctl.campaign.worker_secrets`).
"""

from __future__ import annotations

from urllib.parse import urlsplit, urlunsplit

__all__ = ["MIN_SCRUB_LENGTH", "Secret", "is_secret_variable", "key_hint", "redact_url"]

# Environment variables whose values look like credentials; they are scrubbed from messages too,
# since LiteLLM may read a provider key (e.g. OPENAI_API_KEY) without us ever seeing it.
SECRET_ENV_MARKERS = ("API_KEY", "_TOKEN", "SECRET", "PASSWORD")
MIN_SCRUB_LENGTH = 6  # shorter "keys" are test placeholders; scrubbing them would garble text


def is_secret_variable(name: str) -> bool:
    """Whether the environment variable ``name`` looks like it holds a credential."""
    return any(marker in name.upper() for marker in SECRET_ENV_MARKERS)


class Secret:
    """Holds a credential; its repr and str never show it."""

    __slots__ = ("_value",)

    def __init__(self, value: str) -> None:
        self._value = value

    def reveal(self) -> str:
        return self._value

    def __repr__(self) -> str:
        return "'***'"

    __str__ = __repr__

    def __reduce__(self):  # pickling would write the key wherever the pickle goes
        raise TypeError("API keys are not picklable")


def redact_url(url: str | None) -> str | None:
    """Drop ``user:password@`` from a URL so it can be shown."""
    if url is None:
        return None
    try:
        parts = urlsplit(url)
    except ValueError:
        return "<unparsable url>"
    if parts.username is None and parts.password is None:
        return url
    host = parts.hostname or ""
    if parts.port is not None:
        host += f":{parts.port}"
    return urlunsplit((parts.scheme, f"***@{host}", parts.path, parts.query, parts.fragment))


def key_hint(api_key_env: str | None) -> str:
    return f" in ${api_key_env}" if api_key_env else " (api_key, api_key_env or the provider's variable)"
