"""The import layers of ``docs/decisions.md``, read off the source: a module imports only
from its own package or from a lower layer, the library never from ``jaxsel.cli``, and no
module reaches for another module's private name."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent / "jaxsel"

# Bottom up; a name is the part of a module's path after ``jaxsel.`` up to the next dot.
LAYERS = (
    ("errors", "bitmask", "progress", "caches", "initializers", "options", "__version__"),
    ("data", "distributed", "groups", "stability", "compile_cache"),
    ("reward",),
    ("env",),
    ("agents",),
    ("io",),
    ("search", "models", "plots"),
    ("run",),
    ("sklearn", "export"),
    ("cli",),
    ("train", "baselines", "apply", "classify", "simulate", "launch"),  # python -m shims
)
RANK = {name: i for i, names in enumerate(LAYERS) for name in names}


def _imports(path: Path):
    """(line, imported module, imported name or None) of every jaxsel import in ``path``."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("jaxsel"):
            for alias in node.names:
                yield node.lineno, node.module, alias.name
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("jaxsel"):
                    yield node.lineno, alias.name, None


def _part(module: str, name: str | None) -> str:
    """The layer name of ``from module import name``: ``from jaxsel import env`` is env's."""
    parts = module.split(".")
    if len(parts) == 1:
        return name or "__version__"
    return parts[1]


def _modules():
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT.parent).with_suffix("")
        yield path, rel.parts[1] if len(rel.parts) > 1 else "__init__"


def test_every_library_module_has_a_layer():
    missing = {own for _, own in _modules() if own not in RANK and own != "__init__"}
    assert not missing, f"modules with no layer in LAYERS: {sorted(missing)}"


def test_no_module_imports_a_higher_layer_or_the_cli():
    wrong = []
    for path, own in _modules():
        if own == "__init__":  # the package's lazy PPOSelector
            continue
        for line, module, name in _imports(path):
            other = _part(module, name)
            if other == own:
                continue
            if RANK[other] >= RANK[own]:
                wrong.append(f"{path.relative_to(ROOT.parent)}:{line} ({own}) imports {other}")
    assert not wrong, "\n".join(wrong)


def test_the_models_take_nothing_from_the_agents():
    """The CNN-LSTM classifier stands apart from the RL agents (their shared initializer
    lives below both)."""
    borrowed = [
        f"{path.relative_to(ROOT.parent)}:{line} imports {module}"
        for path, own in _modules()
        if path.parent.name == "models"
        for line, module, name in _imports(path)
        if _part(module, name) == "agents"
    ]
    assert not borrowed, "\n".join(borrowed)


def test_no_module_imports_another_modules_private_name():
    private = [
        f"{path.relative_to(ROOT.parent)}:{line} imports {module}.{name}"
        for path, _ in _modules()
        for line, module, name in _imports(path)
        if name and name.startswith("_") and name != "__version__"
    ]
    assert not private, "\n".join(private)


@pytest.mark.parametrize("bad", ["from jaxsel.cli import parsers", "from jaxsel.run import x"])
def test_the_layer_check_catches_an_upward_import(tmp_path, bad):
    """The check itself: an import from a higher layer in a lower one is reported."""
    path = tmp_path / "reward_mod.py"
    path.write_text(bad + "\n")
    ((_, module, name),) = list(_imports(path))
    assert RANK[_part(module, name)] > RANK["reward"]


def _message_texts(call: ast.Call):
    for arg in call.args:
        for node in ast.walk(arg):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                yield node.value


def test_no_library_error_or_warning_spells_a_command_line_flag():
    """A library refusal names the Python parameter; only ``jaxsel.cli`` speaks of flags
    (``JaxselError.renamed``). ``--xla_…`` is XLA's own flag, named for the CPU device count."""
    flag = re.compile(r"(?<![\w-])--(?!xla_)[a-z][a-z-]*")
    found = []
    for path, own in _modules():
        if own == "cli":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.Call):
                continue
            name = getattr(node.func, "id", None) or getattr(node.func, "attr", None)
            if name not in ("JaxselError", "StorageError", "warn", "write"):
                continue
            for text in _message_texts(node):
                if flag.search(text):
                    found.append(f"{path.relative_to(ROOT.parent)}:{node.lineno}: {text!r}")
    assert not found, "\n".join(found)
