"""Reading configuration files safely: one reader for scenarios, rig scenarios and sweeps.

Every TOML file pamsim reads goes through :func:`read_config_text` and
:func:`parse_toml`, so each failure is a :class:`ConfigError` that names the file and,
where there is one, the line or the key:

- a file that cannot be read (missing, a folder, a device, a NUL in its path, larger
  than :data:`MAX_FILE_BYTES`);
- bytes that are not UTF-8 (with the line and column of the first bad byte);
- TOML syntax errors (with tomllib's line and column);
- an integer literal longer than Python converts (4300 digits), with its line, and any
  integer outside TOML's 64-bit range, with its key (no field takes one, and a message
  that printed it would be as long);
- arrays or inline tables nested deeper than :data:`MAX_DEPTH`, with the line and the
  key (found before parsing, so that the parser never exhausts the stack).

Messages never echo a long value whole: :func:`shown` shortens any value to about
:data:`MAX_SHOWN` characters, and a :class:`ConfigError` lists at most
:data:`MAX_PROBLEMS` problems.
"""
from __future__ import annotations

import math
import re
import reprlib
import stat
import tomllib
import typing
from pathlib import Path

if typing.TYPE_CHECKING:
    from pydantic import BaseModel

#: Largest configuration file read [bytes]: scenarios and sweeps are a few kB.
MAX_FILE_BYTES = 16 * 1024 * 1024
#: Deepest nesting of arrays and inline tables (scenario files need 2).
MAX_DEPTH = 32
#: Characters of a value shown in a message before it is cut.
MAX_SHOWN = 80
#: Problems listed in one message; the rest are counted.
MAX_PROBLEMS = 20
#: Longest ``name`` accepted (characters), and longest ``description``.
MAX_NAME_LENGTH = 200
MAX_DESCRIPTION_LENGTH = 4000
#: Longest path accepted in a file field (characters).
MAX_PATH_LENGTH = 4096

_REPR = reprlib.Repr()
_REPR.maxstring = MAX_SHOWN
_REPR.maxother = MAX_SHOWN
_REPR.maxlong = MAX_SHOWN
_REPR.maxlist = _REPR.maxtuple = _REPR.maxset = 8
_REPR.maxdict = 6
_REPR.maxlevel = 3


def shorten(text: str, limit: int = MAX_SHOWN) -> str:
    """``text`` cut to about ``limit`` characters, saying how long it was."""
    text = str(text)
    if len(text) <= limit:
        return text
    return f"{text[:limit - 20]}... ({len(text)} characters)"


def shown(value) -> str:
    """A short ``repr`` of any value for a message (long strings, lists, dicts cut)."""
    try:
        text = _REPR.repr(value)
    except ValueError:  # an int too long to print
        return "an integer of more than 4300 digits"
    if isinstance(value, str) and len(value) > MAX_SHOWN:
        text += f" ({len(value)} characters)"
    return shorten(text, 2 * MAX_SHOWN)


class ConfigError(ValueError):
    """An invalid configuration file: every problem, each naming its field, unit and range.

    Attributes
    ----------
    source : str
        The file (or ``<string>``) the problems are in.
    problems : list of str
        One line per problem.
    """

    kind = "scenario"

    def __init__(self, source: str, problems: list[str]):
        self.source, self.problems = source, problems
        super().__init__(self._message(source, problems))

    @classmethod
    def _message(cls, source: str, problems: list[str]) -> str:
        listed = [shorten(p, 400) for p in problems[:MAX_PROBLEMS]]
        if len(problems) > MAX_PROBLEMS:
            listed.append(f"... and {len(problems) - MAX_PROBLEMS} more problems")
        listing = "\n".join(f"  - {p}" for p in listed)
        return f"invalid {cls.kind} {shorten(source, 300)}:\n{listing}"


def read_config_text(path: str | Path, error: type[ConfigError] = ConfigError) -> str:
    """The text of a configuration file, or an ``error`` saying why it cannot be read."""
    source = str(path)

    def fail(problem: str):
        return error(source, [problem])

    if "\x00" in source:
        raise fail("cannot read the file: its path contains a NUL character")
    try:
        path = Path(path)
        info = path.stat()
        if stat.S_ISDIR(info.st_mode):
            raise fail("cannot read the file: it is a folder")
        if not stat.S_ISREG(info.st_mode):
            raise fail("cannot read the file: not a regular file")
        if info.st_size > MAX_FILE_BYTES:
            raise fail(f"cannot read the file: {info.st_size} bytes, larger than the "
                       f"{MAX_FILE_BYTES // 2**20} MiB a configuration file may have")
        data = path.read_bytes()
    except OSError as problem:
        raise fail(f"cannot read the file: {problem.strerror or problem}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as problem:
        line = data.count(b"\n", 0, problem.start) + 1
        column = problem.start - (data.rfind(b"\n", 0, problem.start) + 1) + 1
        raise fail(f"line {line}, column {column}: byte 0x{data[problem.start]:02x} is not "
                   "UTF-8 text; save the file as UTF-8") from None


def _line_of(text: str, position: int) -> int:
    return text.count("\n", 0, position) + 1


def _key_on_line(text: str, line: int) -> str:
    content = text.split("\n")[line - 1] if line >= 1 else ""
    match = re.match(r"\s*([A-Za-z0-9_\-\.\"' ]+?)\s*=", content)
    return f" (key {shorten(match.group(1).strip(), 60)!r})" if match else ""


_INTERESTING = re.compile(r"[\n#\"'\[\]{}]")
_BASIC_END = re.compile(r'\\.|"|\n', re.S)
_ML_BASIC_END = re.compile(r'\\.|"""', re.S)


def nesting_problem(text: str, limit: int = MAX_DEPTH) -> str | None:
    """Where arrays or inline tables nest deeper than ``limit``, or None.

    A small scanner over the TOML text that skips strings and comments; it does not
    judge anything else (the parser does).
    """
    depth, i, n = 0, 0, len(text)
    line_start = 0  # index where the current line begins
    while True:
        match = _INTERESTING.search(text, i)
        if match is None:
            return None
        i, c = match.start(), match.group()
        if c == "\n":
            i += 1
            line_start = i
        elif c == "#":
            end = text.find("\n", i)
            i = n if end < 0 else end
        elif c == '"':
            if text.startswith('"""', i):
                j = i + 3
                while True:
                    m = _ML_BASIC_END.search(text, j)
                    if m is None:
                        return None
                    j = m.end()
                    if m.group() == '"""':
                        break
            else:
                j = i + 1
                while True:
                    m = _BASIC_END.search(text, j)
                    if m is None:
                        return None
                    j = m.end()
                    if m.group() in ('"', "\n"):
                        break
            i = j
        elif c == "'":
            quote = "'''" if text.startswith("'''", i) else "'"
            end = text.find(quote, i + len(quote))
            if end < 0:
                return None
            i = end + len(quote)
        elif c == "[" and depth == 0 and not text[line_start:i].strip():
            end = text.find("\n", i)  # a table header [a.b] or [[a]]: skip the line
            i = n if end < 0 else end
        elif c in "[{":
            depth += 1
            if depth > limit:
                line = _line_of(text, i)
                return (f"line {line}{_key_on_line(text, line)}: arrays or inline tables "
                        f"nested more than {limit} levels deep")
            i += 1
        else:
            depth = max(depth - 1, 0)
            i += 1


_LONG_NUMBER = re.compile(r"[0-9A-Fa-f_]{4300,}")


def parse_toml(text: str, source: str = "<string>",
               error: type[ConfigError] = ConfigError) -> dict:
    """Parse TOML text, or raise ``error`` naming the line of the problem."""
    nested = nesting_problem(text)
    if nested is not None:
        raise error(source, [nested])
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as problem:
        raise error(source, [f"not valid TOML: {problem}"]) from None
    except RecursionError:
        raise error(source, [f"not valid TOML: arrays or inline tables nested too deeply "
                             f"(more than {MAX_DEPTH} levels)"]) from None
    except ValueError as problem:  # int() of a literal beyond Python's digit limit
        match = _LONG_NUMBER.search(text)
        where = ""
        if match is not None:
            line = _line_of(text, match.start())
            where = f"line {line}{_key_on_line(text, line)}: "
        if "digits" in str(problem):
            raise error(source, [f"{where}an integer literal with more than 4300 digits; no "
                                 "field takes such a number"]) from None
        raise error(source, [f"{where}not valid TOML: {shorten(str(problem), 200)}"]) from None
    wide = list(_wide_integers(data))
    if wide:  # TOML's integers are 64-bit; a wider one is an error, and no field takes one
        raise error(source, [f"{key}: an integer of {digits} digits, outside TOML's 64-bit "
                             "range (-2^63 .. 2^63 - 1); no field takes such a number"
                             for key, digits in wide])
    return data


def _wide_integers(node, key: str = ""):
    """``(dotted key, decimal digits)`` of every integer of parsed TOML beyond 64 bits."""
    if isinstance(node, dict):
        for name, value in node.items():
            yield from _wide_integers(value, f"{key}.{name}" if key else str(name))
    elif isinstance(node, list):
        for k, value in enumerate(node):
            yield from _wide_integers(value, f"{key}[{k}]")
    elif isinstance(node, int) and not isinstance(node, bool) and not (
            -(2 ** 63) <= node < 2 ** 63):
        yield shown(key) if len(key) > 80 else key, math.floor(
            node.bit_length() * math.log10(2)) + 1


def read_toml(path: str | Path, error: type[ConfigError] = ConfigError) -> dict:
    """:func:`read_config_text` then :func:`parse_toml` of a file."""
    return parse_toml(read_config_text(path, error), str(path), error)


# --- one line per validation error: location, given value, unit and allowed range ---

def model_classes(annotation) -> list:
    """The model classes an annotation may hold (through Optional, Union, Annotated)."""
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        return model_classes(typing.get_args(annotation)[0])
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        out = []
        for arg in typing.get_args(annotation):
            out.extend(model_classes(arg))
        return out
    from pydantic import BaseModel

    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return []


def _annotation_below(annotation, parts: list):
    """A field's annotation as the next location part sees it: for a table of models by
    name (``dict[str, Model]``), the part after the name, and for an array of them
    (``tuple[Model, ...]``, a TOML array of tables), the part after the index (the name or
    index is taken from ``parts``)."""
    stripped = annotation
    if typing.get_origin(stripped) is typing.Annotated:
        stripped = typing.get_args(stripped)[0]
    if typing.get_origin(stripped) is dict:
        args = typing.get_args(stripped)
        if len(args) == 2 and model_classes(args[1]) and parts:
            return args[1], parts.pop(0)
    if typing.get_origin(stripped) in (tuple, list) and parts and isinstance(parts[0], int):
        args = [a for a in typing.get_args(stripped) if a is not Ellipsis]
        if len(args) == 1 and model_classes(args[0]):
            return args[0], parts.pop(0)
    return annotation, None


def _field_at(loc: tuple, root: type[BaseModel]):
    """(model class, field name) that an error location points to, if any."""
    model, field = root, None
    parts = list(loc)
    while parts:
        part = parts.pop(0)
        if not isinstance(part, str) or part not in model.model_fields:
            return model, None
        field = part
        annotation, _ = _annotation_below(model.model_fields[part].annotation, parts)
        candidates = model_classes(annotation)
        if not candidates or not parts:
            return model, field
        if len(candidates) == 1:
            model = candidates[0]
        else:  # a discriminated union: the next part is the tag
            tag = parts.pop(0)
            by_tag = {c.model_fields["kind"].default: c for c in candidates}
            if tag not in by_tag:
                return model, field
            model = by_tag[tag]
        field = None
    return model, field


def _shown_location(loc: tuple, root: type[BaseModel]) -> tuple[str, list[str] | None]:
    """The dotted location without discriminated-union tags, and the tags allowed at
    the union the location ends in (None elsewhere)."""
    model, shown, parts = root, [], list(loc)
    while parts:
        part = parts.pop(0)
        shown.append(shorten(str(part), 60))
        if not isinstance(part, str) or model is None or part not in model.model_fields:
            model = None
            continue
        annotation, key = _annotation_below(model.model_fields[part].annotation, parts)
        if key is not None:
            shown.append(shorten(str(key), 60))
        candidates = model_classes(annotation)
        if len(candidates) > 1:
            tags = [c.model_fields["kind"].default for c in candidates]
            if parts and parts[0] in tags:
                model = candidates[tags.index(parts.pop(0))]
                continue
            if not parts:
                return ".".join(shown), tags
            model = None
        else:
            model = candidates[0] if candidates else None
    return ".".join(shown), None


def _bound(value) -> str:
    """A bound as people read it: the largest 64-bit integer as ``2^63 - 1``."""
    return "2^63 - 1" if isinstance(value, int) and value == 2**63 - 1 else str(value)


def field_range(model: type[BaseModel], name: str) -> str:
    """Human-readable allowed range of a field, with its unit: ``(0, 100] mm``."""
    info = model.model_fields[name]
    unit = (info.json_schema_extra or {}).get("unit", "")
    unit = "" if unit in ("-", "") else f" {unit}"
    low = high = None
    for item in info.metadata:
        for attr, bracket in (("gt", "("), ("ge", "[")):
            if getattr(item, attr, None) is not None:
                low = f"{bracket}{_bound(getattr(item, attr))}"
        for attr, bracket in (("lt", ")"), ("le", "]")):
            if getattr(item, attr, None) is not None:
                high = f"{_bound(getattr(item, attr))}{bracket}"
    if low is None and high is None:
        return unit.strip() or "no bound"
    return f"{low or '(-inf'}, {high or 'inf)'}{unit}"


def describe_error(error: dict, root: type[BaseModel]) -> str:
    """One line for one pydantic error: where, what was given, what is allowed.

    ``root`` is the model that was validated; the line names the field's dotted
    location in it, its unit and its allowed range (:func:`field_range`).
    """
    loc = tuple(error["loc"])
    model, field = _field_at(loc, root)
    kind = error["type"]
    shown_loc, tags = _shown_location(loc, root)
    if kind == "extra_forbidden":
        allowed = ", ".join(model.model_fields)
        return f"{shown_loc}: unknown key; allowed keys here: {allowed}"
    if kind == "union_tag_invalid" or kind == "union_tag_not_found":
        return f"{shown_loc}: 'kind' must be one of {', '.join(tags or [])}"
    if kind == "value_error":
        return f"{shown_loc or 'scenario'}: {error['msg'].removeprefix('Value error, ')}"
    given = error.get("input")
    given_text = "" if isinstance(given, dict) else f" = {shown(given)}"
    if field is not None and field in model.model_fields:
        info = model.model_fields[field]
        unit = (info.json_schema_extra or {}).get("unit", "-")
        doc = info.description or field
        if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
            return f"{shown_loc}{given_text}: out of range; allowed {field_range(model, field)} ({doc})"
        if kind == "missing":
            return f"{shown_loc}: required ({doc}, unit {unit})"
        return f"{shown_loc}{given_text}: {error['msg']} (field: {doc}; unit {unit}; allowed " \
               f"{field_range(model, field)})"
    message = error["msg"].removeprefix("Value error, ")
    return f"{shown_loc or 'scenario'}: {message}"
