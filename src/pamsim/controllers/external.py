"""Controllers from outside pamsim, named in a scenario by import path or entry point.

A scenario's ``[controller] kind`` is one of pamsim's kinds
(:data:`pamsim.controllers.SCENARIO_CONTROLLERS`), or names a controller of your own
(written as ``docs/extending.md`` shows; the loading rules are those of
:mod:`pamsim.extensions`):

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

from importlib import metadata

from pamsim import extensions
from pamsim.extensions import IMPORT_PATH

#: The entry-point group an installed package registers its controllers in.
ENTRY_POINT_GROUP = "pamsim.controllers"


def registered() -> dict[str, metadata.EntryPoint]:
    """The controllers installed packages register (:data:`ENTRY_POINT_GROUP`), by name."""
    return extensions.registered(ENTRY_POINT_GROUP)


def _builtin_kinds() -> list[str]:
    from pamsim.controllers import SCENARIO_CONTROLLERS

    return sorted(SCENARIO_CONTROLLERS)


def params_class(kind: str) -> type:
    """The parameter set of a controller kind that is not one of pamsim's.

    Raises
    ------
    ValueError
        If ``kind`` is neither registered nor an import path, cannot be imported, or
        does not name a controller's parameter set; the message says which and why.
    """
    return extensions.params_class(
        kind, group=ENTRY_POINT_GROUP, what="controller", module_attribute="CONTROLLER_MODULE",
        builtin=f"pamsim's kinds are {', '.join(_builtin_kinds())}")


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
    return extensions.kind_text(type(params), ENTRY_POINT_GROUP, params_class)


__all__ = ["ENTRY_POINT_GROUP", "IMPORT_PATH", "is_external", "kind_text", "params_class",
           "registered"]
