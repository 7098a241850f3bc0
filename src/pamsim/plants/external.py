"""Plants from outside pamsim, named in a scenario file by import path or entry point.

A plant scenario's ``[plant] kind`` names a plant of your own (written as
``docs/extending.md`` shows), by the rules of :mod:`pamsim.extensions`:

- ``kind = "package.module:LiftParams"``: its parameter set's class, whose
  ``PLANT_MODULE`` names the module with the compiled ``rhs_into``;
- ``kind = "package.module"``: a module whose ``PARAMS`` is that class;
- ``kind = "lift"``: a name an installed package registers in the entry-point group
  ``pamsim.plants``, e.g. in its ``pyproject.toml``::

      [project.entry-points."pamsim.plants"]
      lift = "mypackage.lift:LiftParams"

The rest of the ``[plant]`` table is validated by that class.
"""
from __future__ import annotations

from importlib import metadata

from pamsim import extensions

#: The entry-point group an installed package registers its plants in.
ENTRY_POINT_GROUP = "pamsim.plants"
#: pamsim's own plants that a plant scenario names, by kind.
BUILTIN_PLANTS = {"leg": "pamsim.params.leg:LegParams"}
#: What the message on an unknown plant kind says of pamsim's own plants.
BUILTIN = ("pamsim's own plants are the leg (kind = \"leg\"), the paper's knee (a scenario "
           "whose [plant] table has no kind) and the single-muscle rig (a rig scenario, "
           "`pamsim rig`)")


def registered() -> dict[str, metadata.EntryPoint]:
    """The plants installed packages register (:data:`ENTRY_POINT_GROUP`), by name."""
    return extensions.registered(ENTRY_POINT_GROUP)


def params_class(kind: str) -> type:
    """The parameter set a plant kind names.

    Raises
    ------
    ValueError
        If ``kind`` is neither registered nor an import path, cannot be imported, or
        does not name a plant's parameter set; the message says which and why.
    """
    if kind in BUILTIN_PLANTS:
        return extensions.load_path(kind, BUILTIN_PLANTS[kind], "", "plant")
    return extensions.params_class(kind, group=ENTRY_POINT_GROUP, what="plant",
                                   module_attribute="PLANT_MODULE", builtin=BUILTIN)


def kind_text(params) -> str:
    """The ``kind`` a file writes for a plant parameter set: pamsim's name for its own, the
    name a package registers it under, or its class's import path."""
    for name, path in BUILTIN_PLANTS.items():
        if f"{type(params).__module__}:{type(params).__qualname__}" == path:
            return name
    return extensions.kind_text(type(params), ENTRY_POINT_GROUP, params_class)


__all__ = ["ENTRY_POINT_GROUP", "kind_text", "params_class", "registered"]
