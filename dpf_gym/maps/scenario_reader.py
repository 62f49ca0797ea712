"""Reading a parsed scenario file with errors that name the file, the line and the key path
(``moving[1].speed_cm_s``): the reader :mod:`dpf_gym.maps.scenario` checks the schema with."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = ["KeyPath", "Reader", "ScenarioError", "kind_of", "line_table"]

KeyPath = tuple[Any, ...]


class ScenarioError(ValueError):
    """A scenario file is unreadable or breaks the schema; the message says where and why."""


def _dotted(key_path: KeyPath) -> str:
    text = ""
    for part in key_path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text or "(top level)"


class Reader:
    """Schema checks with error messages that carry the file, line and key path."""

    def __init__(self, source: str, lines: Mapping[KeyPath, int], folder: Path | None) -> None:
        self.source = source
        self.lines = lines
        self.folder = folder

    def error(self, key_path: KeyPath, message: str) -> ScenarioError:
        line = None
        for depth in range(len(key_path), -1, -1):  # the key's line, or its parent's
            line = self.lines.get(tuple(key_path[:depth]))
            if line is not None:
                break
        where = f"{self.source}: line {line}" if line is not None else self.source
        return ScenarioError(f"{where}: {_dotted(key_path)}: {message}")

    def mapping(self, value: Any, key_path: KeyPath, allowed: set[str]) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.error(key_path, f"must be a mapping (key: value), found {kind_of(value)}")
        unknown = sorted(str(k) for k in value if k not in allowed)
        if unknown:
            raise self.error(
                (*key_path, unknown[0]), f"unknown key; valid keys here: {sorted(allowed)}"
            )
        return value

    def required(self, mapping: dict[str, Any], key: str, key_path: KeyPath) -> Any:
        if key not in mapping:
            raise self.error(key_path, f"missing required key {key!r}")
        return mapping[key]

    def number(self, value: Any, key_path: KeyPath, low: float | None = None) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(key_path, f"must be a number, found {kind_of(value)} {value!r}")
        if not math.isfinite(value):
            raise self.error(key_path, f"must be finite, found {value!r}")
        if low is not None and value < low:
            raise self.error(key_path, f"must be >= {low:g}, found {value!r}")
        return float(value)

    def integer(self, value: Any, key_path: KeyPath, low: int = 1) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise self.error(key_path, f"must be an integer >= {low}, found {value!r}")
        return value

    def numbers(self, value: Any, key_path: KeyPath, count: int, what: str) -> tuple[float, ...]:
        if not isinstance(value, list) or len(value) != count:
            raise self.error(key_path, f"must be {what}, found {value!r}")
        return tuple(self.number(v, (*key_path, i)) for i, v in enumerate(value))

    def point(self, value: Any, key_path: KeyPath) -> tuple[float, float]:
        x, y = self.numbers(value, key_path, 2, "a point [x_cm, y_cm]")
        return (x, y)

    def value_or_range(self, value: Any, key_path: KeyPath, low: float | None = None):
        """A number (fixed) or ``[low, high]`` (drawn per seed) -> ``(low, high)``."""
        if isinstance(value, list):
            a, b = self.numbers(value, key_path, 2, "a number or a range [low, high]")
            if low is not None and a < low:
                raise self.error(key_path, f"range must lie in [{low:g}, ...], found {value!r}")
            if a > b:
                raise self.error(key_path, f"range [low, high] needs low <= high, found {value!r}")
            return (a, b)
        fixed = self.number(value, key_path, low)
        return (fixed, fixed)

    def path(self, value: Any, key_path: KeyPath) -> str:
        if not isinstance(value, str) or not value:
            raise self.error(key_path, f"must be a file path or name, found {value!r}")
        candidate = Path(value)
        if not candidate.is_absolute() and self.folder is not None:
            resolved = self.folder / candidate
            if resolved.exists() or "/" in value or value.endswith((".map", ".yaml", ".yml")):
                return str(resolved)
        return value


def kind_of(value: Any) -> str:
    return {dict: "a mapping", list: "a list", str: "text", type(None): "nothing"}.get(
        type(value), type(value).__name__
    )


def line_table(node: Any) -> dict[KeyPath, int]:
    """Key path -> 1-based line, from the YAML node tree (marks survive only there)."""
    import yaml

    lines: dict[KeyPath, int] = {}

    def walk(current: Any, key_path: KeyPath) -> None:
        if isinstance(current, yaml.MappingNode):
            for key_node, value_node in current.value:
                child = (*key_path, key_node.value)
                lines[child] = key_node.start_mark.line + 1
                walk(value_node, child)
        elif isinstance(current, yaml.SequenceNode):
            for index, item in enumerate(current.value):
                child = (*key_path, index)
                lines[child] = item.start_mark.line + 1
                walk(item, child)

    if node is not None:
        lines[()] = node.start_mark.line + 1
        walk(node, ())
    return lines
