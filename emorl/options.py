"""Command-line options from the config dataclasses, parsed by tyro, each error one line.

Every command parses its options here (`emorl run`, `sweep`, `report`, `figures`, `view`,
`fidelity`, and a sweep's FIELD=VALUE items), so an option is spelled, typed and checked
the same way everywhere. tyro renders `--help` from the dataclasses and their field
docstrings; its boxed error panels are turned into one line naming the option, because a
sweep's log or a script's stderr should read like the rest of emorl's errors.

The configs validate their own values in `__post_init__`; tyro reports such an error
against the nested config that raised it (`mind.learner`), and `one_line` names the option
(`--mind.learner.hidden-units`) when the message starts with the field's name.
"""

from __future__ import annotations

import ast
import contextlib
import dataclasses
import io
import json
import re
import shlex
import typing
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import tyro
from tyro.constructors import ConstructorRegistry, PrimitiveConstructorSpec, PrimitiveTypeInfo

T = TypeVar("T")

REGISTRY = ConstructorRegistry()
"""tyro's constructors for the types its defaults do not parse as one option."""

INNER = "__tyro-dummy-inner__"
"""tyro's name for the root of the parsed config in its error messages."""

CHOICE = re.compile(r"invalid choice '(.*)' for argument '(.*)'\. Expected one of \((.*)\)\.")
"""tyro's message for a value outside a Literal's choices."""

MISSING_VALUE = re.compile(r"Missing value for argument '(.*)'\. Expected .* values?\.")
"""tyro's message for an option given without its value."""

MISPLACED = re.compile(r"(\S+) \(applied to [^)]*\)")
"""One word of tyro's 'Unrecognized or misplaced options' list, and the command it went to."""

IN_HELP = re.compile(r"in (\S+ \S+) --help")
"""The line under a suggestion that names the command it belongs to."""

NO_PARSE = re.compile(r"Could not find valid parse for arguments: \[(.*)\]")
"""tyro's message for words an option of several values could not read."""

PYTHON_MESSAGES = {
    r"invalid literal for int\(\) with base 10: (.*)": r"\1 is not an integer",
    r"could not convert string to float: (.*)": r"\1 is not a number",
}
"""Python's conversion errors, as tyro passes them on, in the words of the rest of emorl."""

BOX = "│╭╮╰╯|+"
RULE = "─-"
"""The characters of tyro's (rich's) panels, drawn in Unicode or, where the output cannot
take it, in ASCII."""


def _nested_tuple(kind: Any) -> bool:
    """A tuple of tuples (a table such as the emotion dependencies): one JSON option."""
    return typing.get_origin(kind) is tuple and any(
        typing.get_origin(arg) in (tuple, list) for arg in typing.get_args(kind)
    )


def _tuples(value: Any) -> Any:
    return tuple(_tuples(v) for v in value) if isinstance(value, list | tuple) else value


def _table_from_json(args: list[str]) -> Any:
    try:
        value = json.loads(args[0])
    except json.JSONDecodeError:
        value = None
    if not isinstance(value, list):
        raise ValueError(f"{args[0]!r} is not a JSON list of lists, e.g. '[[1, 1], [1, -1]]'")
    return _tuples(value)


@REGISTRY.primitive_rule
def _table_rule(info: PrimitiveTypeInfo) -> PrimitiveConstructorSpec | None:
    """Tables are one JSON value (`--mind.controller.actions '[[1, 1], [1, -1]]'`), not one
    option per row (`--mind.emotions.dependencies.0`), which tyro makes by default."""
    if not _nested_tuple(info.type):
        return None
    return PrimitiveConstructorSpec(
        nargs=1,
        metavar="JSON",
        instance_from_str=_table_from_json,
        is_instance=lambda value: isinstance(value, tuple | list),
        str_from_instance=lambda value: [json.dumps(value)],
    )


def parse(
    kind: Any,
    args: Sequence[str],
    prog: str,
    default: Any = None,
    description: str = "",
    hint: Callable[[str, list[str]], str] | None = None,
) -> Any:
    """Parse `args` into `kind` (a config dataclass, or a union of tyro subcommands).

    `--help` prints the help and exits 0; anything wrong raises ValueError with one line,
    which `hint(message, args)`, where given, may reword with what the caller knows.
    """
    args = list(args)
    command = prog
    names = subcommands(kind)
    if names and args and args[0] in names:
        command = f"{prog} {args[0]}"  # a subcommand's own --help lists its options
    elif names and args and not args[0].startswith("-"):
        _raise(f"unknown command {args[0]!r}; choose one of {', '.join(names)}", prog)
    errors = io.StringIO()
    try:
        with contextlib.redirect_stderr(errors):
            return tyro.cli(
                kind,
                args=args,
                prog=prog,
                default=tyro.MISSING_NONPROP if default is None else default,
                registry=REGISTRY,
                description=description or None,
            )
    except SystemExit as exit:
        if exit.code in (0, None):
            raise
        message = one_line(errors.getvalue(), kind, command)
        if hint is not None:
            message = hint(message, args)
        flag = next((a.split("=", 1)[0] for a in args if a.startswith("--") and "=" in a
                     and message == f"unexpected {a.split('=', 1)[1]!r}"), None)  # fmt: skip
        if flag is not None:  # '--overwrite=maybe': argparse names only the value
            message = f"{flag} is a flag and takes no value: give {flag} alone"
        return _raise(message, command)


def _raise(message: str, command: str) -> Any:
    raise ValueError(f"{message} ({command} --help lists the options)")


def one_line(panel: str, kind: Any = None, command: str = "") -> str:
    """tyro's boxed error panel as one line: its message and a suggestion (only options
    of `command`, as `emorl sweep`, when it is given: tyro also offers other commands')."""
    title = ""
    sections: list[list[str]] = [[]]
    for raw in panel.splitlines():
        raw = raw.strip()
        if raw.startswith(("╭", "+")) and not title and not any(sections):
            title = raw.strip("╭╮+" + RULE + " ")  # a boxed panel's title sits in its top
            continue
        line = raw.strip(BOX).strip()
        if not line or raw.startswith(("╰", "+")):
            continue
        if set(line) <= set(RULE):
            sections.append([])
            continue
        sections[-1].append(line)
    if not title and len(sections) > 1 and len(sections[0]) == 1:
        title = sections.pop(0)[0]  # an unboxed panel (no terminal): title, rule, body
    body = sections[0]
    if title == "Missing subcommand":
        return f"give a command: {', '.join(subcommands(kind))}"
    if title == "Required options":  # 'Missing from emorl report:', 'PATH', its help, ...
        missing = [w for w in body[1:] if w.isupper() or w.startswith("--")]
        return f"missing {', '.join(missing) or 'a required argument'}"
    message = _name_option(" ".join(body) or title or "invalid command line", kind)
    if message.startswith("Unrecognized options: "):
        words = message.split(": ", 1)[1].split(", ")
        options = [w for w in words if w.startswith("-")]
        message = f"unknown option {options[0]}" if options else f"unexpected {words[0]!r}"
    elif message.startswith("Unrecognized or misplaced options:"):  # 'X (applied to Y)'
        words = MISPLACED.findall(message)
        options = [w for w in words if w.startswith("-")]
        message = f"unknown option {options[0]}" if options else f"unexpected {words[0]!r}"
    missing = MISSING_VALUE.fullmatch(message)
    if missing:
        message = f"option {missing.group(1)} needs a value"
    choice = CHOICE.fullmatch(message)
    if choice:
        value, option, allowed = choice.groups()
        message = f"{option} {value!r}: choose one of {allowed.replace(chr(39), '')}"
    typed = message.split("unknown option --", 1)[-1] if "unknown option --" in message else ""
    for section in sections[1:]:
        if section and section[0].startswith("Perhaps you meant"):
            options = [o for o, where in _suggestions(section[1:]) if where in ("", command)]
            options.sort(key=lambda o: o.rsplit(".", 1)[-1].lstrip("-") != typed)  # exact first
            elsewhere = [(o, where) for o, where in _suggestions(section[1:])
                         if where not in ("", command) and o == f"--{typed}"]  # fmt: skip
            if options:
                message += f"; did you mean {' or '.join(options[:3])}?"
            elif elsewhere:
                message += f"; {elsewhere[0][0]} is an option of {elsewhere[0][1]}"
    return message


def _suggestions(lines: list[str]) -> list[tuple[str, str]]:
    """tyro's 'Perhaps you meant' entries: each option, and the command whose help lists
    it ('in emorl run --help'), or '' where the entry names none."""
    entries: list[list[str]] = []
    for line in lines:
        if line.startswith("--"):
            entries.append([line.split()[0], ""])
        elif entries and (where := IN_HELP.fullmatch(line)):
            entries[-1][1] = where.group(1)
    return [(option, where) for option, where in entries]


def _name_option(message: str, kind: Any) -> str:
    """'Error parsing X.mind.learner: hidden_units must be ...' -> '--mind.learner.hidden-units
    must be ...', where the message starts with a field of the config tyro names."""
    found = re.match(r"Error parsing ([\w.\-]+): (.*)", message)
    if not found:
        return message
    where, text = found.groups()
    for python, plain in PYTHON_MESSAGES.items():
        text = re.sub(python, plain, text)
    if where.startswith("-"):  # a value tyro could not convert: it names the option itself
        unparsed = NO_PARSE.fullmatch(text)
        if unparsed:
            words = " ".join(ast.literal_eval(f"[{unparsed.group(1)}]"))
            return f"{where} {words!r}: {_wanted(kind, where)}"
        return f"{where} {text}"
    parts = [p for p in where.split(".") if p != INNER and not p[:1].isupper()]
    prefix = ".".join(parts)
    field = re.match(r"(?:[a-z_]+\.)*([a-z_]+)(?: = )?(.*)", text)
    if field and _has_field(kind, prefix, field.group(1)):
        path = f"{prefix}.{field.group(1)}" if prefix else field.group(1)
        rest = field.group(2)
        return f"--{path.replace('_', '-')}{'' if rest.startswith(':') else ' '}{rest}"
    return text


def _wanted(kind: Any, option: str) -> str:
    """What an option of several values takes, from its field's type."""
    path = option.lstrip("-").replace("-", "_")
    leaf = next((field_paths(c)[path] for c in _dataclasses(kind) if path in field_paths(c)), None)
    items = set(typing.get_args(leaf)) - {Ellipsis}
    if typing.get_origin(leaf) is tuple and items <= {float, int} and items:
        what = "integers" if items == {int} else "numbers"
        return f"give {what} separated by spaces"
    return "not a value this option takes"


def field_paths(cls: type, prefix: str = "") -> dict[str, Any]:
    """Every settable leaf field of a config by dotted path, with its type:
    'mind.controller.reward'."""
    out = {}
    hints = typing.get_type_hints(cls)
    for field in dataclasses.fields(cls):
        kind = hints[field.name]
        path = f"{prefix}{field.name}"
        if dataclasses.is_dataclass(kind):
            out.update(field_paths(kind, path + "."))
        else:
            out[path] = kind
    return out


def _has_field(kind: Any, prefix: str, name: str) -> bool:
    """Whether the config at dotted `prefix` under `kind` (or any subcommand) has `name`."""
    path = f"{prefix}.{name}" if prefix else name
    return any(path in field_paths(cls) for cls in _dataclasses(kind))


def _dataclasses(kind: Any) -> list[type]:
    """The config classes of a dataclass, or of each subcommand of a union."""
    if isinstance(kind, type) and dataclasses.is_dataclass(kind):
        return [kind]
    if typing.get_origin(kind) is typing.Annotated:
        return _dataclasses(typing.get_args(kind)[0])
    return [cls for arg in typing.get_args(kind) for cls in _dataclasses(arg)]


def subcommands(kind: Any) -> list[str]:
    """The names of a union's tyro subcommands, in order."""
    names = []
    for arg in typing.get_args(kind):
        names += [m.name for m in getattr(arg, "__metadata__", ()) if hasattr(m, "name")]
    return names


def parse_value(kind: type[T], default: T, path: str, text: str) -> Any:
    """The typed value of one dotted field from text (a sweep's FIELD=VALUE item), parsed
    as `--FIELD VALUE` would be; booleans are true/false, tuples space-separated values."""
    option = "--" + path.replace("_", "-")
    words = shlex.split(text) if text.strip() else [text]
    leaf = field_paths(kind)[path]
    if leaf is bool:
        if text.strip().lower() not in ("true", "false", "1", "0"):
            raise ValueError(f"{path} = {text!r}: must be true or false")
        args = [option] if text.strip().lower() in ("true", "1") else [_negated(option)]
    elif _nested_tuple(leaf):
        args = [option, text]
    else:
        args = [option, *words]
    config = parse(kind, args, prog="emorl sweep", default=default)
    value: Any = config
    for part in path.split("."):
        value = getattr(value, part)
    return value


def _negated(option: str) -> str:
    head, _, leaf = option[2:].rpartition(".")
    return f"--{head}.no-{leaf}" if head else f"--no-{leaf}"
