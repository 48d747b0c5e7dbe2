"""Write docs/config-reference.md from the pydantic schema of ``coopctl.SystemConfig``.

The page is generated so that it cannot drift from the schema:
``tests/test_config_reference.py`` fails when the committed page differs from
:func:`render`.  Regenerate it from the repository root with

    .venv/bin/python docs/gen_config_reference.py

The schema is walked through pydantic's ``model_fields``: one section per nested
model (list items as ``<i>``, one section per ``object.type``), one table row per
key with its dotted path (what ``coopctl run --set`` takes), type, default,
constraints (from the field's metadata: bounds, lengths) and description (the
field's own, or the first sentence of its section's docstring).  Only
``coopctl``'s public names are used, never a module path, so the page stays the
same when the package's modules move.
"""

from __future__ import annotations

import inspect
import re
import sys
import types
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import annotated_types as at
from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

import coopctl

OUT = Path(__file__).resolve().parent / "config-reference.md"
COMMAND = ".venv/bin/python docs/gen_config_reference.py"
ROLE = re.compile(r":(?:func|class|mod|meth|data|attr):`~?([\w.]+)`")


def slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading (before duplicate numbering)."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _prose(doc: str | None) -> str:
    """A docstring as Markdown: reST literals and roles to code, public names only."""
    if not doc:
        return ""
    text = inspect.cleandoc(doc)

    def role(m: re.Match[str]) -> str:
        name = m.group(1).rsplit(".", 1)[-1]
        return f"`coopctl.{name}`" if name in coopctl.__all__ else name.replace("_", " ")

    text = ROLE.sub(role, text).replace("``", "`")
    return "\n\n".join(" ".join(p.split()) for p in text.split("\n\n"))


def _first_sentence(doc: str | None) -> str:
    """Up to the first ``.`` or ``:`` outside parentheses that ends a word."""
    text = _prose(doc).split("\n\n")[0]
    depth = 0
    for i, ch in enumerate(text):
        depth += {"(": 1, ")": -1}.get(ch, 0)
        if ch in ".:" and depth == 0 and text[i + 1:i + 2] in (" ", ""):
            return text[:i] + "."
    return text + "."


def _strip(tp: Any) -> tuple[Any, list[Any]]:
    """``Annotated[X, ...]`` to X and its metadata (a FieldInfo's metadata flattened)."""
    meta: list[Any] = []
    while get_origin(tp) is Annotated:
        tp, *extra = get_args(tp)
        for e in extra:
            meta.extend(e.metadata if isinstance(e, FieldInfo) else [e])
    return tp, meta


def _alternatives(tp: Any) -> list[Any]:
    if get_origin(tp) in (Union, types.UnionType):
        return list(get_args(tp))
    return [tp]


def _is_model(tp: Any) -> bool:
    return isinstance(tp, type) and issubclass(tp, BaseModel)


BOUNDS = ((at.Gt, "gt", "> "), (at.Ge, "ge", ">= "), (at.Lt, "lt", "< "), (at.Le, "le", "<= "))


def _constraint(meta: list[Any]) -> list[str]:
    """Bounds and lengths of a field's metadata (annotated_types, as pydantic keeps them)."""
    out: list[str] = []
    lo = [m.min_length for m in meta if isinstance(m, at.MinLen)]
    hi = [m.max_length for m in meta if isinstance(m, at.MaxLen)]
    for m in meta:
        for kind, attr, sign in BOUNDS:
            if isinstance(m, kind):
                out.append(sign + _value(getattr(m, attr)))
    if lo and hi and lo[0] == hi[0]:
        out.append(f"length {lo[0]}")
    else:
        out += [f"length >= {n}" for n in lo if n] + [f"length <= {n}" for n in hi]
    return out


def _type(tp: Any) -> tuple[str, list[str]]:
    """A readable type and the constraints nested in it (list items' lengths)."""
    tp, meta = _strip(tp)
    cons = _constraint(meta)
    alts = _alternatives(tp)
    if len(alts) > 1 and all(_is_model(_strip(a)[0]) for a in alts):
        return "section, one of " + str(len(alts)), cons
    if len(alts) > 1:
        parts, inner = [], list(cons)
        for a in alts:
            s, c = _type(a)
            parts.append(s)
            inner.extend(c)
        return " or ".join(parts), inner
    if tp is type(None):
        return "null", cons
    if get_origin(tp) is Literal:
        return " or ".join(f'"{v}"' if isinstance(v, str) else str(v) for v in get_args(tp)), cons
    if get_origin(tp) is list:
        item, item_cons = _type(get_args(tp)[0])
        if _is_model(_strip(get_args(tp)[0])[0]):
            return "list of sections", cons
        return f"list[{item}]", cons + [f"items: {c}" for c in item_cons]
    if _is_model(tp):
        return "section", cons
    return {float: "float", int: "int", bool: "bool", str: "str"}.get(tp, str(tp)), cons


def _value(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return str(v) if isinstance(v, str) else repr(v)


def _default(f: FieldInfo) -> str:
    if f.default is PydanticUndefined and f.default_factory is None:
        return "**required**"
    v = f.get_default(call_default_factory=True)
    if isinstance(v, BaseModel):
        return "every key's default"
    return f"`{_value(v)}`"


def _models(tp: Any) -> list[type[BaseModel]]:
    """The models a field holds (directly, in a list, or as union alternatives)."""
    tp, _ = _strip(tp)
    out: list[type[BaseModel]] = []
    for a in _alternatives(tp):
        a, _ = _strip(a)
        if get_origin(a) is list:
            out.extend(_models(get_args(a)[0]))
        elif _is_model(a):
            out.append(a)
    return out


def _heading(path: str, model: type[BaseModel]) -> str:
    kind = model.model_fields.get("type")
    tag = ""
    if kind is not None and get_origin(kind.annotation) is Literal and kind.is_required():
        tag = " (type: " + " or ".join(map(str, get_args(kind.annotation))) + ")"
    return f"`{path}`{tag}" if path else "Top level"


def _sections(model: type[BaseModel], path: str, out: list[str],
              done: set[tuple[type[BaseModel], str]]) -> None:
    """Append the section of ``model`` at ``path`` and, depth first, its subsections
    (each (model, path) once: ``object.modes`` is one section for every object type)."""
    done.add((model, path))
    rows: list[str] = []
    subs: list[tuple[type[BaseModel], str]] = []
    head = _heading(path, model)
    out += [f"## {head}", ""]
    if _prose(model.__doc__):
        out += [_prose(model.__doc__), ""]
    for name, f in model.model_fields.items():
        key = f"{path}.{name}" if path else name
        tp, cons = _type(f.annotation)
        cons = _constraint(list(f.metadata)) + cons
        if f.discriminator:
            cons.append(f"chosen by `{key}.{f.discriminator}`")
        desc = " ".join((f.description or "").split())
        models = _models(f.annotation)
        islist = get_origin(_strip(f.annotation)[0]) is list or any(
            get_origin(_strip(a)[0]) is list for a in _alternatives(_strip(f.annotation)[0]))
        sub_path = f"{key}.<i>" if islist else key
        links = []
        for m in models:
            sub_head = _heading(sub_path, m)
            links.append(f"[{sub_head}](#{slug(sub_head)})")
            subs.append((m, sub_path))
        if links:
            what = (_first_sentence(models[0].__doc__) if len(models) == 1
                    else "One section per value of `" + f"{key}.{f.discriminator}" + "`:")
            desc = " ".join(x for x in (desc, what, ", ".join(links)) if x)
        rows.append(f"| `{key}` | {tp} | {_default(f)} | {', '.join(cons)} | {desc} |")
    out += ["| key | type | default | constraints | description |", "|---|---|---|---|---|",
            *rows, ""]
    for m, p in subs:
        if (m, p) not in done:
            _sections(m, p, out, done)


def _all_models(model: type[BaseModel], seen: list[type[BaseModel]]) -> list[type[BaseModel]]:
    if model not in seen:
        seen.append(model)
        for f in model.model_fields.values():
            for m in _models(f.annotation):
                _all_models(m, seen)
    return seen


def render() -> str:
    """The page: an introduction, then one section per nested model of the schema."""
    models = _all_models(coopctl.SystemConfig, [])
    forbid = all(m.model_config.get("extra") == "forbid" for m in models)
    finite = all(m.model_config.get("allow_inf_nan") is False for m in models)
    out = [
        "# Configuration reference",
        "",
        "<!-- Generated by docs/gen_config_reference.py from the schema of "
        "coopctl.SystemConfig: do not edit; regenerate with "
        f"`{COMMAND}` (tests/test_config_reference.py checks it). -->",
        "",
        "Every key of a YAML config, generated from the pydantic schema of "
        "`coopctl.SystemConfig` (run `" + COMMAND + "` to regenerate it). A key's "
        "dotted path is what `coopctl run --set` and `coopctl sweep --grid` take; "
        "`<i>` stands for a list index (`arms.0.base.position`). Units are SI "
        "(m, rad, kg, s, N, N m) unless a section says otherwise. For what the "
        "keys mean together, with examples, see [configs.md](configs.md).",
        "",
    ]
    rules = []
    if forbid:
        rules.append("an unknown key is an error (the message lists the valid keys at its "
                     "level)")
    if finite:
        rules.append("NaN and infinity are refused in every number")
    if rules:
        out += ["In every section " + "; ".join(rules) + ". A config is checked against "
                "this schema as a whole before anything runs; building the system then "
                "checks what the schema cannot (cross-key checks such as `plant.dt` "
                "dividing the control period).", ""]
    out += ["Sections:", ""]
    body: list[str] = []
    _sections(coopctl.SystemConfig, "", body, set())
    heads = [line[3:] for line in body if line.startswith("## ")]
    out += [f"- [{h}](#{slug(h)})" for h in heads] + [""] + body
    return "\n".join(out).rstrip("\n") + "\n"


if __name__ == "__main__":
    OUT.write_text(render(), encoding="utf-8")
    print(f"wrote {OUT} ({OUT.stat().st_size} bytes)", file=sys.stderr)
