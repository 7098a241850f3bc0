"""Controllers from outside pamsim, named in a scenario by import path or entry point.

A scenario's ``[controller] kind`` is one of pamsim's kinds
(:data:`pamsim.controllers.SCENARIO_CONTROLLERS`), or names a controller of your own
(written as ``docs/extending.md`` shows):

- ``kind = "package.module:LiftPDParams"``: its parameter set's class, whose
  ``CONTROLLER_MODULE`` names the module with the compiled ``update``;
- ``kind = "package.module"``: that controller module, whose ``PARAMS`` is its set;
- ``kind = "lift-pd"``: a name an installed package registers in the entry-point group
  ``pamsim.controllers`` (the value is one of the two forms above), e.g. in its
  ``pyproject.toml``::

      [project.entry-points."pamsim.controllers"]
      lift-pd = "mypackage.lift_pd:LiftPDParams"

The rest of the ``[controller]`` table is validated by that class. The module is
imported as Python imports any module (an installed package, or a folder on
``PYTHONPATH``): pamsim adds neither the scenario's folder nor the working folder to
the import path, so a file can name only code that is installed already; it refuses
modules of Python's standard library and ``__main__`` modules (importing some of them acts,
and none holds a controller).
"""
from __future__ import annotations

import importlib
import re
import sys
from importlib import metadata

#: The entry-point group an installed package registers its controllers in.
ENTRY_POINT_GROUP = "pamsim.controllers"
#: ``package.module`` or ``package.module:Class``: dotted Python identifiers.
IMPORT_PATH = re.compile(r"[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*(?::[A-Za-z_]\w*)?")


def registered() -> dict[str, metadata.EntryPoint]:
    """The controllers installed packages register (:data:`ENTRY_POINT_GROUP`), by name."""
    return {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}


def _builtin_kinds() -> list[str]:
    from pamsim.controllers import SCENARIO_CONTROLLERS

    return sorted(SCENARIO_CONTROLLERS)


def _load(kind: str, path: str, where: str):
    """The object an import path names; a ValueError that says why not."""
    if not IMPORT_PATH.fullmatch(path):
        raise ValueError(f"controller kind {kind!r}{where}: {path!r} is not an import path "
                         "'package.module:Class' or 'package.module'")
    module_name, _, attribute = path.partition(":")
    parts = module_name.split(".")
    if parts[0] in sys.stdlib_module_names or any(p.startswith("__") for p in parts):
        raise ValueError(f"controller kind {kind!r}{where}: {module_name!r} is "
                         + ("a module of Python's standard library" if parts[0] in
                            sys.stdlib_module_names else "a __main__ or private module")
                         + ", which holds no controller (pamsim does not import it: importing "
                           "some of them acts)")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        raise ValueError(
            f"controller kind {kind!r}{where}: no module named {error.name!r}; a controller "
            "of your own must be importable: install its package, or put its folder on "
            "PYTHONPATH") from None
    except Exception as error:  # the user's module failed while it was imported
        raise ValueError(f"controller kind {kind!r}{where}: importing {module_name!r} failed: "
                         f"{type(error).__name__}: {error}") from None
    if not attribute:
        if not hasattr(module, "PARAMS"):
            raise ValueError(f"controller kind {kind!r}{where}: module {module_name!r} has no "
                             "PARAMS (its parameter set); name the class as "
                             f"'{module_name}:ClassName'")
        return module.PARAMS
    try:
        return getattr(module, attribute)
    except AttributeError:
        raise ValueError(f"controller kind {kind!r}{where}: module {module_name!r} has no "
                         f"{attribute!r}") from None


def params_class(kind: str) -> type:
    """The parameter set of a controller kind that is not one of pamsim's.

    Raises
    ------
    ValueError
        If ``kind`` is neither registered nor an import path, cannot be imported, or
        does not name a controller's parameter set; the message says which and why.
    """
    entry = registered().get(kind)
    if entry is not None:
        cls = _load(kind, entry.value.replace(" ", ""),
                    f" (registered by {entry.dist.name if entry.dist else 'a package'})")
    elif "." in kind or ":" in kind:
        cls = _load(kind, kind, "")
    else:
        extra = sorted(registered())
        raise ValueError(
            f"unknown controller kind {kind!r}; pamsim's kinds are {', '.join(_builtin_kinds())}"
            + (f", installed packages register {', '.join(extra)}" if extra else "")
            + "; a controller of your own is named by its import path, "
              "'package.module:ParamsClass'")
    from pydantic import BaseModel

    if not (isinstance(cls, type) and issubclass(cls, BaseModel)):
        raise ValueError(f"controller kind {kind!r}: names {cls!r}, not a parameter set (a "
                         "pydantic model class)")
    if not isinstance(getattr(cls, "CONTROLLER_MODULE", None), str):
        raise ValueError(f"controller kind {kind!r}: {cls.__name__} names no compiled module "
                         "in the class attribute CONTROLLER_MODULE")
    return cls


def is_external(params) -> bool:
    """Whether a controller parameter set is not one of pamsim's own."""
    from pamsim.controllers import SCENARIO_CONTROLLERS

    module = SCENARIO_CONTROLLERS.get(getattr(params, "kind", None))
    return module is None or type(params) is not module.PARAMS


def kind_text(params) -> str:
    """The ``kind`` a scenario file writes for a controller parameter set: pamsim's kind,
    the name a package registers it under, or its class's import path."""
    if not is_external(params):
        return params.kind
    cls = type(params)
    for name, entry in registered().items():
        try:
            if params_class(name) is cls:
                return name
        except ValueError:
            continue
    return f"{cls.__module__}:{cls.__qualname__}"


__all__ = ["ENTRY_POINT_GROUP", "IMPORT_PATH", "is_external", "kind_text", "params_class",
           "registered"]
