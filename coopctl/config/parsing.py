"""Reading and validating a YAML config, with errors that name the key and the fix."""

from __future__ import annotations

import types
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import yaml
from pydantic import BaseModel, ValidationError

from coopctl.config.schema import SystemConfig
from coopctl.errors import ConfigError


def _field_path(loc: tuple[int | str, ...] | list[int | str]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _alternatives(annotation: Any) -> list[Any]:
    """Return an annotation's alternatives: ``Annotated`` and ``None`` stripped, unions split."""
    origin = get_origin(annotation)
    if origin is Annotated:
        return _alternatives(get_args(annotation)[0])
    if origin is Union or origin is types.UnionType:
        return [a for arg in get_args(annotation) for a in _alternatives(arg)]
    if annotation is type(None):
        return []
    return [annotation]


def _is_model(annotation: Any) -> bool:
    return isinstance(annotation, type) and issubclass(annotation, BaseModel)


def _type_tags(model: type[BaseModel]) -> tuple[Any, ...]:
    f = model.model_fields.get("type")
    if f is None or get_origin(f.annotation) is not Literal:
        return ()
    return get_args(f.annotation)


def _type_name(annotation: Any) -> str:
    """Return a short name of a type annotation, as pydantic tags union members.

    For example ``list[float]``.
    """
    origin = get_origin(annotation)
    if origin is Annotated:
        return _type_name(get_args(annotation)[0])
    if origin is list:
        return f"list[{', '.join(_type_name(a) for a in get_args(annotation))}]"
    if origin is Literal:
        return " | ".join(repr(a) for a in get_args(annotation))
    return annotation.__name__ if isinstance(annotation, type) else str(annotation)


def schema_fields(annotation: Any, value: Any = None) -> dict[str, Any] | None:
    """Return the keys a mapping of this schema annotation may hold, with their annotations.

    Parameters
    ----------
    annotation
        A field annotation of the config schema (e.g. ``SystemConfig``).
    value
        The mapping at that place, if any: a union of sections (``object``) is
        narrowed to the member its ``type`` names.

    Returns
    -------
    dict or None
        Field name -> annotation, in declaration order; None if the annotation
        holds no section (a number, a string, a list).
    """
    models = [a for a in _alternatives(annotation) if _is_model(a)]
    if not models:
        return None
    if isinstance(value, dict) and len(models) > 1:
        match = [m for m in models if value.get("type") in _type_tags(m)]
        models = match or models
    out: dict[str, Any] = {}
    for m in models:
        for name, f in m.model_fields.items():
            out.setdefault(name, f.annotation)
    return out


def schema_item(annotation: Any) -> Any | None:
    """Return the item annotation of a list in this schema annotation (None: no list)."""
    for a in _alternatives(annotation):
        if get_origin(a) is list:
            args = get_args(a)
            return args[0] if args else Any
    return None


def unknown_key_message(key: str, parent: str, fields: dict[str, Any]) -> str:
    """Return the message for an unknown ``key`` under ``parent``.

    ``parent`` is a dotted path, '' at the top.
    """
    where = f"under '{parent}'" if parent else "at the top level"
    return (f"unknown field '{key}'; remove it or check its spelling; valid keys {where}: "
            + ", ".join(fields))


def _walk_loc(loc: tuple[int | str, ...], data: Any
              ) -> tuple[list[int | str], dict[str, Any] | None, Any]:
    """Return a pydantic error location without its union tags.

    The path, the fields of the section holding the last key, and the last union of
    plain types split on the way (None if none: then its members' errors are
    alternatives).
    """
    ann: Any = SystemConfig
    value = data
    path: list[int | str] = []
    parent: dict[str, Any] | None = None
    union: Any = None
    for part in loc:
        if isinstance(part, int):
            item = schema_item(ann)
            ann = item if item is not None else Any
            value = value[part] if isinstance(value, list) and -len(value) <= part < len(
                value) else None
            path.append(part)
            continue
        fields = schema_fields(ann, value)
        if fields is not None and part in fields:
            parent = fields
            ann = fields[part]
            value = value.get(part) if isinstance(value, dict) else None
            path.append(part)
            continue
        alts = _alternatives(ann)
        tagged = [a for a in alts if (_is_model(a) and part in _type_tags(a))
                  or _type_name(a) == part]
        if len(alts) > 1 and tagged:  # a union member's tag
            if not _is_model(tagged[0]):
                union = ann
            ann = tagged[0]
            continue
        parent = fields
        path.append(part)  # an unknown key
        ann = Any
    return path, parent, union


def parse_config(data: dict[str, Any]) -> SystemConfig:
    """Validate a configuration mapping.

    Raises
    ------
    ConfigError
        Naming the first invalid field (dotted path, list items as ``[i]``) and what
        it expects: the valid keys for an unknown key, the choices for a choice, the
        bound for a range, the accepted types for a field of several.
    """
    try:
        return SystemConfig.model_validate(data)
    except ValidationError as exc:
        errors = exc.errors()
        err = errors[0]
        path, parent, union = _walk_loc(tuple(err["loc"]), data)
        msg = err["msg"]
        if err["type"] == "missing":
            msg = "required field is missing; add it to the config"
        elif err["type"] == "finite_number":
            msg = (f"must be a finite number, got {err.get('input')!r}; NaN and infinity are "
                   "not accepted: give a finite value")
        elif err["type"] == "extra_forbidden":
            msg = unknown_key_message(str(path[-1]), _field_path(path[:-1]), parent or {})
        elif err["type"] in ("union_tag_invalid", "union_tag_not_found"):
            ctx = err.get("ctx") or {}
            union_ann = (parent or {}).get(str(path[-1])) if path else None
            tags = ", ".join(repr(t) for m in _alternatives(union_ann) if _is_model(m)
                             for t in _type_tags(m))
            path.append(str(ctx.get("discriminator", "'type'")).strip("'"))
            msg = (f"unknown type {ctx.get('tag')!r}; choose one of {tags}"
                   if err["type"] == "union_tag_invalid"
                   else f"required field is missing; choose one of {tags}")
        else:
            if not isinstance(err.get("input"), dict | list):
                msg += f" (got {err.get('input')!r})"
            if union is not None:
                msg += "; the field takes " + " or ".join(
                    _type_name(a) for a in _alternatives(union))
        raise ConfigError(_field_path(path), msg) from None


def _yaml_syntax_message(exc: yaml.YAMLError, text: str) -> str:
    """Where (1-based line and column) and what yaml's error is, and how to fix it."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None)
    if isinstance(exc, yaml.reader.ReaderError):
        line = text[: exc.position].count("\n") + 1
        char = chr(exc.character) if isinstance(exc.character, int) else exc.character
        return (f"not valid YAML at line {line}: {exc.reason} ({char!r}); remove the "
                "control character, or write it as an escape in a double-quoted string")
    if mark is None or problem is None:
        detail = " ".join(str(exc).split())
        return f"not valid YAML: {detail}; fix the file's syntax"
    context = getattr(exc, "context", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}"
    return (f"not valid YAML at {where}: {problem}" + (f" ({context})" if context else "")
            + "; fix the syntax there (indentation, a ':' after each key, closed brackets and "
            "quotes; quote a value that holds ': ' or ' #')")


def read_yaml_mapping(path: str | Path) -> dict[str, Any]:
    """Read the top-level mapping of a YAML config file, as UTF-8.

    Raises
    ------
    ConfigError
        Naming the file: not found, a folder, unreadable, not UTF-8, not valid
        YAML (with yaml's line and column) or not a mapping.
    """
    p = Path(path)
    if p.is_dir():
        raise ConfigError(str(path), "is a folder, not a config file; give the path of a "
                          "YAML file (e.g. configs/paper_rigid.yaml)")
    if not p.is_file():
        raise ConfigError(str(path), "config file not found")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ConfigError(str(path), f"cannot read the config file ({exc.strerror or exc}); "
                          "check its permissions") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise ConfigError(str(path), f"not UTF-8 text (byte {exc.start}, line {line}: "
                          f"{raw[exc.start:exc.start + 1]!r}); save the file as UTF-8") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(str(path), _yaml_syntax_message(exc, text)) from None
    if not isinstance(data, dict):
        got = "an empty file" if data is None else f"a {type(data).__name__}"
        raise ConfigError(str(path), f"the file must hold a YAML mapping (key: value lines), "
                          f"got {got}")
    return data


def load_config(path: str | Path) -> SystemConfig:
    """Read and validate a YAML config file.

    Raises
    ------
    ConfigError
        For a file that cannot be read as a YAML mapping (see
        :func:`read_yaml_mapping`) or an invalid field (see :func:`parse_config`).
    """
    return parse_config(read_yaml_mapping(path))
