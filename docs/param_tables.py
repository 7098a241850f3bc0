"""Sphinx directive ``.. pamsim-params:: module.Class``: a parameter set's fields as a table.

One row per field: its TOML key, unit, default, allowed range, meaning and the source of
its default, read from the field's own metadata (:func:`pamsim.params.base.quantity`), so
the reference pages and the validation messages say the same thing.
"""
from __future__ import annotations

import importlib
import typing

from docutils import nodes
from docutils.parsers.rst import Directive
from pydantic import BaseModel

COLUMNS = (("field", 18), ("unit", 7), ("default", 9), ("allowed", 14), ("meaning", 30),
           ("source of the default", 22))


def _entry(text: str, literal: bool = False) -> nodes.entry:
    body = nodes.literal(text=text) if literal else nodes.Text(text)
    return nodes.entry("", nodes.paragraph("", "", body))


def _default(info) -> str:
    if info.is_required():
        return "(required)"
    default = info.default
    if isinstance(default, BaseModel):
        return "(table)"
    if default is None:
        return "(empty)"
    if isinstance(default, (dict, list)) and not default:
        return "(none)"
    return str(default)


def _allowed(model, name: str, info) -> str:
    """Its options for a choice, its range (as validation states it) otherwise."""
    from pamsim.scenarios import field_range

    if isinstance(info.default, BaseModel):
        return ""
    if typing.get_origin(info.annotation) is typing.Literal:
        return "one of: " + ", ".join(str(a) for a in typing.get_args(info.annotation))
    if info.annotation is bool:
        return "true or false"
    if str in (info.annotation, *typing.get_args(info.annotation)):
        longest = next((item.max_length for item in info.metadata
                        if getattr(item, "max_length", None) is not None), None)
        return "text" + ("" if longest is None else f", up to {longest} characters")
    return field_range(model, name)


class ParamsTable(Directive):
    """The table of one parameter set, named by its dotted import path."""

    required_arguments = 1
    has_content = False

    def run(self):
        module_name, class_name = self.arguments[0].rsplit(".", 1)
        model = getattr(importlib.import_module(module_name), class_name)
        table = nodes.table()
        group = nodes.tgroup(cols=len(COLUMNS))
        table += group
        for _, width in COLUMNS:
            group += nodes.colspec(colwidth=width)
        head = nodes.thead()
        head += nodes.row("", *[_entry(title) for title, _ in COLUMNS])
        group += head
        body = nodes.tbody()
        for name, info in model.model_fields.items():
            extra = info.json_schema_extra or {}
            if not isinstance(extra, dict):
                extra = {}
            unit = extra.get("unit", "")
            body += nodes.row("", _entry(name, literal=True), _entry(unit or ""),
                              _entry(_default(info)),
                              _entry(_allowed(model, name, info)),
                              _entry(info.description or ""), _entry(extra.get("source", "")))
        group += body
        return [table]


def setup(app):
    app.add_directive("pamsim-params", ParamsTable)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
