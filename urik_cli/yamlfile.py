"""Reading a YAML input (path spec or robot file) with the limits a user's file must keep:
bounded size, text not binary, nesting at most `MAX_DEPTH` deep, no key given twice, no
aliases that expand beyond `MAX_NODES` nodes. Every refusal names the file, line and key."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .errors import InputError, UrikError

__all__ = ["load_yaml", "read_text_file", "MAX_DEPTH", "MAX_BYTES"]

#: Deepest nesting of mappings/lists accepted (urik's specs need 6).
MAX_DEPTH = 64
#: Largest YAML file read [bytes] (urik's specs are a few kB).
MAX_BYTES = 16 << 20
#: Most nodes a document may expand to through aliases ("billion laughs").
MAX_NODES = 200_000
_SNIFF = 1 << 16
#: Largest |integer| taken from YAML (beyond it float() overflows or the value is no quantity).
MAX_INT = 10 ** 15


def read_text_file(path: str | Path, error: type[UrikError] = InputError,
                   max_bytes: int | None = MAX_BYTES, what: str = "file") -> str:
    """UTF-8 text of ``path`` (BOM dropped), refusing a missing file, a folder, a binary file
    (NUL byte in its first 64 KiB), non-UTF-8 bytes and, when ``max_bytes`` is set, a file
    larger than that, before reading it whole."""
    p = Path(path)
    src = str(path)
    try:
        with open(p, "rb") as f:
            size = _size(f)
            if max_bytes is not None and size > max_bytes:
                raise error(f"{size:,} bytes is far too large for a {what} (at most "
                            f"{max_bytes:,})", where=src, fix="check that this is the right file")
            head = f.read(_SNIFF)
            nul = head.find(b"\0")
            if nul >= 0:
                raise error(f"binary data (NUL byte at offset {nul}), not a text {what}",
                            where=src, fix="give a UTF-8 text file")
            data = head + f.read()
    except FileNotFoundError:
        raise error(f"cannot read {what}: file not found", where=src,
                    fix="check the path and the current directory") from None
    except IsADirectoryError:
        raise error(f"is a directory, not a {what}", where=src,
                    fix="give the path of a file") from None
    except OSError as e:
        raise error(f"cannot read {what}: {e.strerror}", where=src) from None
    nul = data.find(b"\0")
    if nul >= 0:
        raise error(f"binary data (NUL byte at offset {nul}), not a text {what}",
                    where=src, fix="give a UTF-8 text file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise error(f"not UTF-8 text (byte {e.start})", where=src,
                    fix="save the file as UTF-8 text") from None
    return text[1:] if text.startswith("\ufeff") else text


def _size(f: Any) -> int:
    import os

    try:
        return os.fstat(f.fileno()).st_size
    except OSError:  # pragma: no cover
        return 0


def _expanded_size(root: Any, source: str, error: type[UrikError]) -> int:
    """Number of values ``root`` stands for once every alias is expanded (each anchored node
    counted where it is used); more than `MAX_NODES`, or an alias inside its own anchor, is
    refused (readers of the document would walk every copy)."""
    size: dict[int, int] = {}
    busy: set[int] = set()

    def walk(node: Any) -> int:
        key = id(node)
        if key in size:
            return size[key]
        if key in busy:
            raise error("an alias refers to the node that contains it",
                        where=f"{source}:{node.start_mark.line + 1}",
                        fix="write the values out; no recursive aliases")
        busy.add(key)
        n = 1
        if isinstance(node.value, list):
            for item in node.value:
                n += sum(walk(x) for x in item) if isinstance(item, tuple) else walk(item)
                if n > MAX_NODES:
                    raise error(f"the document expands to more than {MAX_NODES:,} values "
                                "(aliases)", where=f"{source}:{node.start_mark.line + 1}",
                                fix="write the values out; do not nest aliases")
        busy.discard(key)
        size[key] = n
        return n

    return walk(root)


def load_yaml(text: str, source: str, error: type[UrikError] = InputError) -> Any:
    """``yaml.safe_load`` of ``text`` with the limits of the module docstring; ``error`` is
    raised naming ``source:LINE`` (and the key, for a duplicate)."""
    import yaml

    class Loader(yaml.SafeLoader):
        depth = 0

        def compose_node(self, parent, index):  # type: ignore[no-untyped-def]
            Loader.depth += 1
            try:
                if Loader.depth > MAX_DEPTH:
                    mark = self.peek_event().start_mark
                    raise error(f"nested more than {MAX_DEPTH} levels deep",
                                where=f"{source}:{mark.line + 1}",
                                fix="a path spec or robot file needs only a few levels")
                return super().compose_node(parent, index)
            finally:
                Loader.depth -= 1

        def get_single_node(self):  # type: ignore[no-untyped-def]
            node = super().get_single_node()
            if node is not None:
                _expanded_size(node, source, error)
            return node

        def construct_mapping(self, node, deep=False):  # type: ignore[no-untyped-def]
            seen: dict[Any, int] = {}
            for key_node, _ in node.value:
                try:
                    key = self.construct_object(key_node, deep=True)
                    hash(key)
                except (TypeError, yaml.YAMLError):
                    continue  # unhashable keys: the schema names them
                line = key_node.start_mark.line + 1
                if key in seen:
                    raise error(f"key '{key}' given twice (lines {seen[key]} and {line})",
                                where=f"{source}:{line}",
                                fix="keep one of them: YAML would silently take the last")
                seen[key] = line
            return super().construct_mapping(node, deep)

    def construct_int(loader, node):  # type: ignore[no-untyped-def]
        line = f"{source}:{node.start_mark.line + 1}"
        try:
            v = yaml.SafeLoader.construct_yaml_int(loader, node)
        except ValueError:  # more digits than Python converts
            v = None
        if v is None or abs(v) > MAX_INT:
            raise error(f"integer {str(node.value)[:20]}... is too large", where=line,
                        fix="write a number of sensible size")
        return v

    Loader.add_constructor("tag:yaml.org,2002:int", construct_int)
    try:
        return yaml.load(text, Loader=Loader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        loc = f"{source}:{mark.line + 1}" if mark else source
        prob = getattr(e, "problem", None) or "syntax error"
        raise error(f"not valid YAML: {prob}", where=loc,
                    fix="check indentation, colons and brackets") from None
