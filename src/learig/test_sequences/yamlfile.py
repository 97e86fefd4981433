"""YAML with line numbers, so a bad sequence names the line of the bad field."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from learig.errors import SequenceError


class LineMap(dict):
    """A mapping that remembers the line of itself and of each key (1-based)."""

    line: int = 0
    key_lines: dict[str, int]

    def line_of(self, key: str) -> int:
        """Line of ``key`` (or of the mapping itself when the key is absent)."""
        return self.key_lines.get(key, self.line)


class LineList(list):
    """A list that remembers its line and each item's line (1-based)."""

    line: int = 0
    item_lines: list[int]


class _Loader(yaml.SafeLoader):
    """Safe loader that keeps line numbers on mappings and lists."""


class _DuplicateKeyError(Exception):
    def __init__(self, key: str, line: int) -> None:
        self.key, self.line = key, line


def _mapping(loader: _Loader, node: yaml.MappingNode) -> LineMap:
    m = LineMap()
    m.line = node.start_mark.line + 1
    m.key_lines = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        if key in m:
            raise _DuplicateKeyError(str(key), key_node.start_mark.line + 1)
        m[key] = loader.construct_object(value_node, deep=True)
        m.key_lines[str(key)] = key_node.start_mark.line + 1
    return m


def _sequence(loader: _Loader, node: yaml.SequenceNode) -> LineList:
    items = LineList(loader.construct_object(n, deep=True) for n in node.value)
    items.line = node.start_mark.line + 1
    items.item_lines = [n.start_mark.line + 1 for n in node.value]
    return items


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping)
_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, _sequence)


def load_yaml(text: str, source: str) -> Any:
    """Parse YAML text keeping line numbers.

    Raises
    ------
    SequenceError
        For a syntax error (with its line) or a duplicate key.
    """
    try:
        return yaml.load(text, Loader=_Loader)
    except _DuplicateKeyError as dup:
        raise SequenceError(source, dup.key, "duplicate key", dup.line) from None
    except yaml.MarkedYAMLError as err:
        line = err.problem_mark.line + 1 if err.problem_mark is not None else None
        raise SequenceError(source, "", f"not valid YAML: {err.problem}", line) from err
    except yaml.YAMLError as err:
        raise SequenceError(source, "", f"not valid YAML: {err}") from err


def read_yaml(path: str | Path) -> Any:
    """Read and parse a YAML file keeping line numbers (see :func:`load_yaml`)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as err:
        raise SequenceError(path, "", f"cannot read: {err.strerror}") from err
    except UnicodeDecodeError as err:
        raise SequenceError(path, "", f"not UTF-8 text (byte {err.start})") from err
    return load_yaml(text, str(path))
