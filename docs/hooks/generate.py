"""mkdocs hook: the reference tables of the docs, generated from the package at build time.

A page asks for a table with an HTML comment on a line of its own::

    <!-- generate: config_fields -->          every field of the env config dataclasses
    <!-- generate: config_fields MovingBodyConfig -->   one dataclass of dpf_gym.config
    <!-- generate: env_ids -->                every registered ``dpf_gym/`` id
    <!-- generate: agents -->                 every agent of dpf_gym.agents.AGENTS
    <!-- generate: agent_params NAME -->      one agent's Params, nested groups as group.field
    <!-- generate: cli_options -->            every ``dpf-gym`` subcommand and its options

and :func:`on_page_markdown` replaces the comment with the table. Nothing is copied by
hand, so a field, parameter, id or option added to the code appears in the docs at the next
build, and a table asked for that no longer exists fails the build.

Descriptions come from the docstrings: a field's ``#:`` comment in the source, else its
entry in the ``Attributes:`` section of its class or a base class. Units come from the
field name's suffix (``_cm``, ``_s``, ``_deg``...), ranges from the checks its class's
``__post_init__`` makes, or from the description.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import re
import textwrap
from collections.abc import Callable, Iterator
from functools import cache
from typing import Any

_MARKER = re.compile(r"^<!-- generate: ([a-z_]+)(?: ([A-Za-z0-9_]+))? -->$", re.MULTILINE)

#: name suffixes (after a trailing ``_range``) -> unit, longest first
_UNITS: tuple[tuple[str, str], ...] = (
    ("_deg_per_sqrt_s", "deg/√s"),
    ("_cm_s", "cm/s"),
    ("_per_cm", "1/cm"),
    ("_per_s", "1/s"),
    ("_cm2", "cm²"),
    ("_cm", "cm"),
    ("_deg", "deg"),
    ("_rad", "rad"),
    ("_steps", "steps"),
    ("_mb", "MB"),
    ("_s", "s"),
)


# -- text ------------------------------------------------------------------------------------


def markdown_text(text: str) -> str:
    """Docstring text as one Markdown table cell: roles and RST literals made Markdown."""
    text = re.sub(r":[a-z]+:`~?([^`]+)`", lambda m: f"`{m.group(1).split('.')[-1]}`", text)
    text = text.replace("``", "`")
    text = " ".join(text.split())
    return text.replace("|", "\\|")


def unit_of(name: str) -> str:
    """The unit a field name's suffix states (``speed_cm_s_range`` -> ``cm/s``), or ``""``."""
    stem = name.removesuffix("_range")
    for suffix, unit in _UNITS:
        if stem.endswith(suffix):
            return unit
    return ""


def table(columns: list[str], rows: list[list[str]]) -> str:
    """A Markdown table."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(cell or " " for cell in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def code(value: Any) -> str:
    """A value as inline code in a cell."""
    return "`" + repr(value).replace("|", "\\|") + "`"


# -- dataclass fields ------------------------------------------------------------------------


def attribute_docs(cls: type) -> dict[str, str]:
    """Field name -> description, from ``#:`` comments and ``Attributes:`` sections of
    ``cls`` and its bases (the class nearest ``cls`` wins)."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if klass is object:
            continue
        docs.update(_attributes_section(inspect.getdoc(klass) or ""))
        docs.update(_comment_docs(klass))
    return docs


def _attributes_section(doc: str) -> dict[str, str]:
    entries: dict[str, str] = {}
    lines = doc.splitlines()
    try:
        start = next(i for i, line in enumerate(lines) if line.strip() == "Attributes:")
    except StopIteration:
        return entries
    indent, name = None, None
    for line in lines[start + 1 :]:
        if not line.strip():
            continue
        width = len(line) - len(line.lstrip())
        if indent is None:
            indent = width
        if width < indent:
            break
        match = re.match(r"\s*([A-Za-z_][A-Za-z0-9_]*)(?: \([^)]*\))?:\s*(.*)", line)
        if width == indent and match:
            name = match.group(1)
            entries[name] = match.group(2)
        elif name is not None:
            entries[name] += " " + line.strip()
    return entries


def _comment_docs(cls: type) -> dict[str, str]:
    """``#:`` comment lines directly above an annotated field in the class body."""
    try:
        source = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}
    docs: dict[str, str] = {}
    pending: list[str] = []
    for line in source.splitlines():
        stripped = line.strip()
        if stripped.startswith("#:"):
            pending.append(stripped[2:].strip())
            continue
        match = re.match(r"([A-Za-z_][A-Za-z0-9_]*)\s*:", stripped)
        if match and pending:
            docs[match.group(1)] = " ".join(pending)
        pending = []
    return docs


_CHECKS: dict[str, Callable[[list[ast.expr]], str]] = {
    "_positive": lambda args: "> 0",
    "_non_negative": lambda args: ">= 0",
    "_finite": lambda args: "finite",
    "_point": lambda args: "a point (x, y)",
}


def validated_ranges(cls: type) -> dict[str, list[str]]:
    """Field name -> what ``cls.__post_init__`` enforces, read from its source."""
    method = cls.__dict__.get("__post_init__")
    if method is None:
        return {}
    namespace = vars(inspect.getmodule(cls))
    tree = ast.parse(textwrap.dedent(inspect.getsource(method)))
    found: dict[str, list[str]] = {}
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)):
            continue
        args = node.args
        if len(args) < 2 or not isinstance(args[1], ast.Constant):
            continue
        name, func = str(args[1].value), node.func.id
        if func in _CHECKS:
            text = _CHECKS[func](args)
        elif func == "_range_pair":
            low = next((k.value for k in node.keywords if k.arg == "low"), None)
            low_text = ast.literal_eval(low) if low is not None else 0.0
            text = f"a pair {low_text:g} <= low <= high"
        elif func == "_fail" and len(args) >= 4:
            text = _message(args[3], namespace)
        else:
            continue
        if text and text not in found.setdefault(name, []):
            found[name].append(text)
    return found


def _message(node: ast.expr, namespace: dict[str, Any]) -> str:
    """A check's message: a string, or an f-string whose module constants are filled in."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if not isinstance(node, ast.JoinedStr):
        return ""
    parts = []
    for value in node.values:
        if isinstance(value, ast.Constant):
            parts.append(str(value.value))
        elif isinstance(value, ast.FormattedValue) and isinstance(value.value, ast.Name):
            parts.append(str(namespace.get(value.value.id, value.value.id)))
        else:
            parts.append("...")
    return "".join(parts)


def _default(field: dataclasses.Field) -> str:
    if field.default is not dataclasses.MISSING:
        return code(field.default)
    if field.default_factory is not dataclasses.MISSING:
        value = field.default_factory()
        return "(nested)" if dataclasses.is_dataclass(value) else code(value)
    return "required"


def walk_fields(cls: type, prefix: str = "") -> Iterator[tuple[str, dataclasses.Field, type]]:
    """Every field of a dataclass, nested dataclass fields as ``group.field``."""
    for field in dataclasses.fields(cls):
        default = field.default
        if field.default_factory is not dataclasses.MISSING:
            default = field.default_factory()
        if dataclasses.is_dataclass(default) and not isinstance(default, type):
            yield from walk_fields(type(default), f"{prefix}{field.name}.")
        else:
            yield f"{prefix}{field.name}", field, cls


def field_rows(cls: type, with_range: bool = True) -> list[list[str]]:
    """One row per (nested) field: name, type, default, unit, range, description."""
    rows = []
    for name, field, owner in walk_fields(cls):
        docs = attribute_docs(owner)
        ranges = validated_ranges(owner).get(field.name, [])
        row = [f"`{name}`", markdown_text(str(field.type)), _default(field), unit_of(name)]
        if with_range:
            row.append(markdown_text("; ".join(ranges)))
        row.append(markdown_text(docs.get(field.name, "")))
        rows.append(row)
    return rows


# -- the generators --------------------------------------------------------------------------


def config_fields(name: str | None = None) -> str:
    """The env config fields (every ``gym.make`` override), or one dataclass of config."""
    from dpf_gym import config

    columns = ["field", "type", "default", "unit", "range", "description"]
    if name is not None:
        return table(columns, field_rows(getattr(config, name)))
    sections = [(f.name, f.default_factory) for f in dataclasses.fields(config.EnvConfig)]
    out = []
    for section, factory in sections:
        cls = factory if isinstance(factory, type) else type(factory())
        out += [f"**`{section}`** (`{cls.__name__}`)", "", table(columns, field_rows(cls))]
        if cls is config.WorldConfig:
            random = config.RandomWorldConfig
            out += [f"**`random`** (`{random.__name__}`, `dpf_gym/Random-v0` only)", ""]
            out.append(table(columns, field_rows(random)))
    return "\n".join(out)


def env_ids() -> str:
    """Every registered ``dpf_gym/`` id with its entry point, episode length and options."""
    import gymnasium as gym

    import dpf_gym  # noqa: F401 - registers the ids

    rows = []
    for env_id, spec in sorted(gym.registry.items()):
        if not env_id.startswith("dpf_gym/"):
            continue
        steps = spec.max_episode_steps or "from the scenario file"
        kwargs = ", ".join(f"{k}={v!r}" for k, v in spec.kwargs.items())
        entry = str(spec.entry_point).replace(":", ".")
        rows.append([f"`{env_id}`", str(steps), f"`{kwargs}`" if kwargs else "", f"`{entry}`"])
    return table(["id", "max episode steps", "registered with", "entry point"], rows)


@cache
def _agents() -> dict[str, type]:
    import dpf_gym.rl  # noqa: F401 - registers the "rl" agent
    from dpf_gym.agents import AGENTS

    return dict(AGENTS)


def _summary(cls: type) -> str:
    doc = inspect.getdoc(cls) or ""
    return markdown_text(doc.split("\n\n")[0])


def agents() -> str:
    """Every registered agent: its class, whether it is privileged, its first docstring line."""
    rows = []
    for name, cls in _agents().items():
        privileged = "yes" if getattr(cls, "privileged", False) else "no"
        rows.append([f"`{name}`", f"`{cls.__name__}`", privileged, _summary(cls)])
    return table(["name", "class", "privileged", "what it is"], rows)


def agent_params(name: str | None) -> str:
    """The Params dataclass of one agent: every field with its default and description."""
    if name not in _agents():
        raise ValueError(f"no agent {name!r}; registered: {sorted(_agents())}")
    params = _agents()[name].Params
    rows = field_rows(params, with_range=False)
    sharing = [f"`{n}`" for n, cls in _agents().items() if cls.Params is params]
    verb = "takes" if len(sharing) == 1 else "take"
    head = f"{' and '.join(sharing)} {verb} `{params.__name__}` (`{name}:KEY=VALUE` in a spec):\n\n"
    return head + table(["parameter", "type", "default", "unit", "description"], rows)


def _subcommands() -> dict[str, argparse.ArgumentParser]:
    from dpf_gym.cli import build_parser

    parser = build_parser()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _option_row(action: argparse.Action) -> list[str]:
    flags = ", ".join(f"`{f}`" for f in action.option_strings) or f"`{action.dest}`"
    if action.choices:
        value = " \\| ".join(f"`{c}`" for c in action.choices)
    elif action.nargs == 0:
        value = ""
    else:
        value = f"`{action.metavar or action.dest.upper()}`"
    default = action.default
    shown = "" if default in (None, False, argparse.SUPPRESS) else code(default)
    return [flags, value, shown, markdown_text(action.help or "")]


def cli_options() -> str:
    """Every subcommand of ``dpf-gym`` with the table of its options."""
    out = []
    for name, parser in _subcommands().items():
        rows = [
            _option_row(action)
            for action in parser._actions
            if not isinstance(action, argparse._HelpAction)
        ]
        out += [f"### `dpf-gym {name}`", "", markdown_text(parser.description or ""), ""]
        if rows:
            out.append(table(["option", "value", "default", "what it does"], rows))
        else:
            out += ["No options.", ""]
    return "\n".join(out)


GENERATORS: dict[str, Callable[..., str]] = {
    "config_fields": config_fields,
    "env_ids": env_ids,
    "agents": agents,
    "agent_params": agent_params,
    "cli_options": cli_options,
}


def expand(markdown: str) -> str:
    """``markdown`` with every ``<!-- generate: ... -->`` line replaced by its table.

    Raises:
        ValueError: a marker names no generator (the message lists them).
    """

    def replace(match: re.Match) -> str:
        kind, argument = match.group(1), match.group(2)
        if kind not in GENERATORS:
            raise ValueError(f"unknown table {kind!r} in the docs; known: {sorted(GENERATORS)}")
        generator = GENERATORS[kind]
        return generator(argument) if argument is not None else generator()

    return _MARKER.sub(replace, markdown)


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    """mkdocs event: expand the generated tables of one page."""
    return expand(markdown)
