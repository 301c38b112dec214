"""JSON schemas shipped with urik (``schemas/`` in a source tree, ``urik_cli/schemas`` in a
wheel)."""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path
from typing import Any

from .errors import InputError, UrikError

__all__ = ["schema_path", "load_schema", "validate"]


def schema_path(name: str) -> Path:
    """Path of ``<name>.schema.json``: inside the installed package, else the source tree."""
    fname = f"{name}.schema.json"
    here = Path(__file__).resolve().parent
    for cand in (here / "schemas" / fname, here.parent / "schemas" / fname):
        if cand.is_file():
            return cand
    raise FileNotFoundError(f"schema {fname} is missing from the urik installation")


@cache
def load_schema(name: str) -> dict[str, Any]:
    return json.loads(schema_path(name).read_text(encoding="utf-8"))


def _key_path(path: Any) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(top level)"


def validate(doc: Any, name: str, where: str, error: type[UrikError] = InputError) -> None:
    """Validate ``doc`` against schema ``name``; raise ``error`` naming the key path of the
    first (deepest-relevant) problem."""
    import jsonschema

    schema = load_schema(name)
    validator = jsonschema.Draft202012Validator(schema)
    errors = sorted(validator.iter_errors(doc), key=lambda e: (list(e.absolute_path), e.message))
    if not errors:
        return
    best = jsonschema.exceptions.best_match(errors)
    key = _key_path(best.absolute_path)
    msg = best.message
    desc = best.schema.get("description") if isinstance(best.schema, dict) else None
    if best.validator in ("pattern", "oneOf", "anyOf") and desc:
        # a regex or "is not valid under any of the given schemas" tells a user nothing
        msg = f"{best.instance!r} is not {desc}"
    if len(msg) > 160:
        msg = msg[:157] + "..."
    raise error(msg, where=f"{where}: {key}", fix=f"see schemas/{name}.schema.json")
