"""Every key of a config dataclass with its type, default and description (``--help-config``).

The descriptions are the comments already written beside the fields — a trailing ``# ...``
on the field's line, else the block of comment lines just above it — read from the class's
source with :mod:`ast` and :mod:`tokenize`. The comment is the one place a setting is
documented, so the help cannot drift from the code, and a new field is documented the way
every existing one is. (Without the source, e.g. a ``.pyc``-only install, descriptions are empty.)
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import io
import textwrap
import tokenize
import types
import typing
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class KeyHelp:
    """One settable key: ``key`` is dotted (``ppo.learning_rate``), as ``--set`` and presets spell it."""

    key: str
    type: str
    default: Any
    help: str


def _comments_by_line(source: str) -> tuple[dict[int, str], set[int]]:
    """Comment text per line (1-based), and the lines that hold nothing but a comment."""
    comments: dict[int, str] = {}
    code_lines: set[int] = set()
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            comments[tok.start[0]] = tok.string.lstrip("#").strip()
        elif tok.type not in (tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT, tokenize.ENDMARKER):
            code_lines.update(range(tok.start[0], tok.end[0] + 1))
    return comments, set(comments) - code_lines


def field_comments(cls: type) -> dict[str, str]:
    """``{field name: its comment}`` for the annotated fields of ``cls`` that have one."""
    try:
        source = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}
    comments, comment_only = _comments_by_line(source)
    class_node = ast.parse(source).body[0]
    found: dict[str, str] = {}
    for node in getattr(class_node, "body", []):
        if not (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)):
            continue
        trailing = comments.get(node.end_lineno or node.lineno) if (node.end_lineno or node.lineno) not in comment_only else None
        block: list[str] = []
        line = node.lineno - 1
        while line in comment_only:
            block.insert(0, comments[line])
            line -= 1
        text = trailing or " ".join(block)
        if text:
            found[node.target.id] = text
    return found


def type_name(annotation: Any) -> str:
    """A short spelling of a field's type: ``relu|tanh``, ``list[int]``, ``float|None``."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin is typing.Literal:
        return "|".join(str(a) for a in args)
    if origin in (typing.Union, types.UnionType):
        return "|".join(type_name(a) for a in args)
    if origin is not None:
        return f"{getattr(origin, '__name__', str(origin))}[{', '.join(type_name(a) for a in args)}]"
    if annotation is type(None):
        return "None"
    return getattr(annotation, "__name__", str(annotation))


def describe_config(cls: type, prefix: str = "", instance: Any = None) -> list[KeyHelp]:
    """Every leaf key of the dataclass ``cls``, nested dataclasses flattened with dotted names.

    Defaults are read off an instance (``cls()`` unless given), so a nested section whose
    default comes from a factory (e.g. PPO with CleanRL's settings) shows what it really starts at.
    """
    instance = cls() if instance is None else instance
    hints = typing.get_type_hints(cls)
    comments = field_comments(cls)
    rows: list[KeyHelp] = []
    for f in dataclasses.fields(cls):
        key = f"{prefix}{f.name}"
        value = getattr(instance, f.name)
        if dataclasses.is_dataclass(hints[f.name]):
            rows += describe_config(hints[f.name], f"{key}.", value)
        else:
            rows.append(KeyHelp(key, type_name(hints[f.name]), value, comments.get(f.name, "")))
    return rows


def format_config_help(cls: type, width: int = 100) -> str:
    """The ``--help-config`` text: one entry per key, ``key  type = default`` then its description."""
    lines = [
        f"Configuration keys ({cls.__name__}). Set any of them with --set KEY=VALUE (repeatable; the value",
        "is read as YAML: 8, 0.5, true, [256, 256]); a preset YAML holds the same keys, nested. Defaults",
        "are the built-in ones; a preset changes some of them.",
        "",
    ]
    for row in describe_config(cls):
        default = repr(row.default) if isinstance(row.default, str) else row.default
        lines.append(f"  {row.key}  {row.type} = {default}")
        if row.help:
            lines += textwrap.wrap(row.help, width=width, initial_indent="      ", subsequent_indent="      ")
    return "\n".join(lines)
