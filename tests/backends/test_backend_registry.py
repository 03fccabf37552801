"""resolve_backend: the accepted spec forms, clear errors, and lazy provider imports."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import textwrap

import pytest

from autoctl.backends import ScriptedBackend, litellm_backend, registry, resolve_backend
from autoctl.backends.litellm_backend import LiteLLMBackend
from autoctl.errors import BackendError, BackendUnavailable, UserInputError


def test_backend_object_is_returned_as_is():
    backend = ScriptedBackend(["x"])
    assert resolve_backend(backend) is backend


def test_options_with_a_backend_object_are_an_error():
    with pytest.raises(UserInputError, match="already-built backend") as info:
        resolve_backend(ScriptedBackend(["x"]), timeout_s=3)
    assert info.value.field == "backend"


@pytest.mark.parametrize("spec", ["litellm:openai/gpt-4o-mini", "litellm:ollama/llama3", "  LiteLLM:openai/gpt-4o-mini "])
def test_litellm_specs_resolve_with_options(spec):
    backend = resolve_backend(spec, api_base="http://127.0.0.1:1/v1", timeout_s=5)
    assert isinstance(backend, LiteLLMBackend)
    assert backend.name == "litellm:" + spec.strip().split(":", 1)[1]
    assert backend.timeout_s == 5


@pytest.mark.parametrize(
    "spec",
    ["gpt-4o", "litellm", "litellm:", "litellm:gpt-4o-mini", "litellm:/x", "template:fancy", "openai:gpt-4o", "", 42, None],
)
def test_unknown_forms_list_the_accepted_ones(spec):
    with pytest.raises(UserInputError) as info:
        resolve_backend(spec)  # type: ignore[arg-type]
    assert info.value.field == "backend"
    message = str(info.value)
    assert "'template'" in message and "litellm:<provider>/<model>" in message and "litellm:openai/gpt-4o-mini" in message


def test_unknown_option_is_a_user_error_naming_the_accepted_ones():
    with pytest.raises(UserInputError, match="timeout_seconds") as info:
        resolve_backend("litellm:openai/gpt-4o-mini", timeout_seconds=5)
    assert "timeout_s" in str(info.value)


def test_template_resolves_lazily_or_says_why_not():
    if importlib.util.find_spec("autoctl.backends.template") is None:
        with pytest.raises(BackendError, match="'template' backend could not be loaded"):
            resolve_backend("template")
    else:
        assert resolve_backend("template").name == "template"


def test_missing_provider_module_is_a_clear_backend_error(monkeypatch):
    monkeypatch.setitem(registry._PROVIDERS, "template", "autoctl.backends._no_such_module:TemplateBackend")
    with pytest.raises(BackendError, match="incomplete") as info:
        resolve_backend("template")
    assert not isinstance(info.value, BackendUnavailable)


def test_missing_third_party_dependency_says_what_to_install(monkeypatch, tmp_path):
    (tmp_path / "autoctl_fake_provider.py").write_text("import autoctl_absent_dependency\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(registry._PROVIDERS, "template", "autoctl_fake_provider:TemplateBackend")
    with pytest.raises(BackendUnavailable, match="pip install autoctl_absent_dependency"):
        resolve_backend("template")


def test_missing_litellm_says_pip_install_litellm(monkeypatch):
    monkeypatch.setitem(sys.modules, "litellm", None)  # makes `import litellm` fail as if absent
    monkeypatch.setattr(litellm_backend, "_litellm_module", None)
    with pytest.raises(BackendUnavailable, match="pip install litellm"):
        resolve_backend("litellm:openai/gpt-4o-mini")
    assert isinstance(BackendUnavailable("x"), ImportError)


def test_missing_litellm_at_first_request_says_pip_install_litellm(monkeypatch):
    from autoctl.backends import GenerationRequest

    backend = LiteLLMBackend("openai/gpt-4o-mini")
    monkeypatch.setitem(sys.modules, "litellm", None)
    monkeypatch.setattr(litellm_backend, "_litellm_module", None)
    with pytest.raises(BackendUnavailable, match="pip install litellm"):
        backend.generate(GenerationRequest("pairing", "", "hi", max_output_tokens=8, attempt=1))


def test_importing_and_resolving_do_not_import_litellm():
    # A fresh interpreter: this test process may already hold litellm from other tests.
    code = textwrap.dedent(
        """
        import sys
        import autoctl, autoctl.backends, autoctl.backends.registry
        assert "litellm" not in sys.modules, "import autoctl.backends imported litellm"
        assert "autoctl.backends.litellm_backend" not in sys.modules
        from autoctl.backends import resolve_backend
        backend = resolve_backend("litellm:openai/gpt-4o-mini")
        assert "litellm" not in sys.modules, "resolving a LiteLLM backend imported litellm"
        print(backend.name)
        """
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "litellm:openai/gpt-4o-mini"
