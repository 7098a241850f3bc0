"""Code from outside pamsim, named in a file by import path or by a registered name.

A scenario names a controller or a plant of your own (written as ``docs/extending.md``
shows) by

- ``"package.module:ParamsClass"``: its parameter set's class;
- ``"package.module"``: a module whose ``PARAMS`` is that class;
- a name an installed package registers in an entry-point group
  (``pamsim.controllers``, ``pamsim.plants``), whose value is one of the two forms above.

The module is imported as Python imports any module (an installed package, or a folder
on ``PYTHONPATH``): pamsim adds neither the scenario's folder nor the working folder to
the import path, so a file can name only code that is installed already; it refuses
modules of Python's standard library and ``__main__`` or private modules (importing
some of them acts, and none holds a plant or a controller).
"""
from __future__ import annotations

import importlib
import re
import sys
from importlib import metadata

#: ``package.module`` or ``package.module:Class``: dotted Python identifiers.
IMPORT_PATH = re.compile(r"[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*(?::[A-Za-z_]\w*)?")


def registered(group: str) -> dict[str, metadata.EntryPoint]:
    """What installed packages register in the entry-point group ``group``, by name."""
    return {ep.name: ep for ep in metadata.entry_points(group=group)}


def load_path(kind: str, path: str, where: str, what: str):
    """The object the import path ``path`` names, for the ``what`` (``"controller"``,
    ``"plant"``) kind ``kind``; a ValueError that says why not."""
    if not IMPORT_PATH.fullmatch(path):
        raise ValueError(f"{what} kind {kind!r}{where}: {path!r} is not an import path "
                         "'package.module:Class' or 'package.module'")
    module_name, _, attribute = path.partition(":")
    parts = module_name.split(".")
    if parts[0] in sys.stdlib_module_names or any(p.startswith("__") for p in parts):
        raise ValueError(f"{what} kind {kind!r}{where}: {module_name!r} is "
                         + ("a module of Python's standard library" if parts[0] in
                            sys.stdlib_module_names else "a __main__ or private module")
                         + f", which holds no {what} (pamsim does not import it: importing "
                           "some of them acts)")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        raise ValueError(
            f"{what} kind {kind!r}{where}: no module named {error.name!r}; a {what} "
            "of your own must be importable: install its package, or put its folder on "
            "PYTHONPATH") from None
    except Exception as error:  # the user's module failed while it was imported
        raise ValueError(f"{what} kind {kind!r}{where}: importing {module_name!r} failed: "
                         f"{type(error).__name__}: {error}") from None
    if not attribute:
        if not hasattr(module, "PARAMS"):
            raise ValueError(f"{what} kind {kind!r}{where}: module {module_name!r} has no "
                             "PARAMS (its parameter set); name the class as "
                             f"'{module_name}:ClassName'")
        return module.PARAMS
    try:
        return getattr(module, attribute)
    except AttributeError:
        raise ValueError(f"{what} kind {kind!r}{where}: module {module_name!r} has no "
                         f"{attribute!r}") from None


def params_class(kind: str, *, group: str, what: str, module_attribute: str,
                 builtin: str) -> type:
    """The parameter set a ``what`` kind names (registered in ``group``, or an import
    path), checked to be a pydantic model whose class names its compiled module in
    ``module_attribute``; ``builtin`` says what pamsim's own kinds are, for the message
    on an unknown name.

    Raises
    ------
    ValueError
        If ``kind`` is neither registered nor an import path, cannot be imported, or
        does not name a parameter set; the message says which and why.
    """
    entries = registered(group)
    entry = entries.get(kind)
    if entry is not None:
        cls = load_path(kind, entry.value.replace(" ", ""),
                        f" (registered by {entry.dist.name if entry.dist else 'a package'})",
                        what)
    elif "." in kind or ":" in kind:
        cls = load_path(kind, kind, "", what)
    else:
        extra = sorted(entries)
        raise ValueError(
            f"unknown {what} kind {kind!r}; {builtin}"
            + (f", installed packages register {', '.join(extra)}" if extra else "")
            + f"; a {what} of your own is named by its import path, "
              "'package.module:ParamsClass'")
    from pydantic import BaseModel

    if not (isinstance(cls, type) and issubclass(cls, BaseModel)):
        raise ValueError(f"{what} kind {kind!r}: names {cls!r}, not a parameter set (a "
                         "pydantic model class)")
    if not isinstance(getattr(cls, module_attribute, None), str):
        raise ValueError(f"{what} kind {kind!r}: {cls.__name__} names no compiled module "
                         f"in the class attribute {module_attribute}")
    return cls


def kind_text(cls: type, group: str, resolve) -> str:
    """The kind a file writes for the class ``cls``: the name a package registers it under
    in ``group`` (``resolve(name)`` gives a name's class), or its import path."""
    for name in registered(group):
        try:
            if resolve(name) is cls:
                return name
        except ValueError:
            continue
    return f"{cls.__module__}:{cls.__qualname__}"


__all__ = ["IMPORT_PATH", "kind_text", "load_path", "params_class", "registered"]
