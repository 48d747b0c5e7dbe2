"""docs/config-reference.md is what docs/gen_config_reference.py renders from the schema.

The page is generated from ``coopctl.SystemConfig`` so that it cannot drift: a
change to the schema (a key, a default, a bound, a docstring) without regenerating
the page fails here, and the message names the command that regenerates it.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import coopctl

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "docs" / "gen_config_reference.py"
PAGE = ROOT / "docs" / "config-reference.md"
REGENERATE = ".venv/bin/python docs/gen_config_reference.py"


def _generator() -> ModuleType:
    """The script, imported by path (docs/ is not a package)."""
    spec = importlib.util.spec_from_file_location("gen_config_reference", SCRIPT)
    assert spec is not None and spec.loader is not None, SCRIPT
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_committed_page_is_the_rendered_schema() -> None:
    """The committed page equals ``render()``; the message says how to regenerate it."""
    rendered = _generator().render()
    committed = PAGE.read_text(encoding="utf-8") if PAGE.exists() else ""
    if committed != rendered:
        old, new = committed.splitlines(), rendered.splitlines()
        first = next((i for i, (a, b) in enumerate(zip(old, new, strict=False)) if a != b),
                     min(len(old), len(new)))
        raise AssertionError(
            f"{PAGE.relative_to(ROOT)} is stale (it differs from the schema of "
            f"coopctl.SystemConfig from line {first + 1} on: committed "
            f"{old[first] if first < len(old) else '<end of file>'!r}, rendered "
            f"{new[first] if first < len(new) else '<end of file>'!r}); regenerate it "
            f"from the repository root with: {REGENERATE}")


def test_page_covers_every_key() -> None:
    """Every key of the schema, nested sections included, has its row on the page
    (a check of the walk itself, so that a new kind of field is not silently left out)."""
    text = _generator().render()

    def keys(model: type, path: str) -> list[str]:
        out = []
        for name, field in model.model_fields.items():
            key = f"{path}.{name}" if path else name
            out.append(key)
            args = [field.annotation]
            while args:
                tp = args.pop()
                args.extend(getattr(tp, "__args__", ()))
                if isinstance(tp, type) and hasattr(tp, "model_fields"):
                    islist = "list[" in str(field.annotation)
                    out += keys(tp, f"{key}.<i>" if islist else key)
        return out

    expected = set(keys(coopctl.SystemConfig, ""))
    missing = sorted(k for k in expected if f"| `{k}` |" not in text)
    assert not missing, f"keys without a row in the reference: {missing}"
    assert len(expected) > 150, len(expected)
