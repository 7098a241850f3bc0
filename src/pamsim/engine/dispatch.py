"""One dispatch for every run: the kernel of a plant, flow law, controller and tableau.

:func:`kernel` renders the step module of the plant, flow law and tableau
(:func:`pamsim.engine.codegen.render_step`) and the kernel module that imports it
(:func:`pamsim.engine.codegen.render_kernel`) the first time a combination is asked
for, writes them into pamsim's
compiled-kernel cache (a folder named by the hash of pamsim's compiled sources,
so an edit to a law renders and compiles afresh) and imports it; numba caches its
machine code beside it. Every entry point (``simulate``, ``simulate_batch``,
``simulate_open_loop``, sweeps, tuning, the oracle, the adapters) takes its
kernel from here.
"""
from __future__ import annotations

import importlib.util
import os
import sys
import tempfile
import types
from pathlib import Path

from pamsim import _jit_cache
from pamsim.engine.codegen import module_path, render_kernel, render_outputs, render_step
from pamsim.engine.tableau import TABLEAUS, ButcherTableau

_LOADED: dict[str, types.ModuleType] = {}
_DESCRIPTIONS: dict[str, str] = {}


def description(module_name: str) -> str:
    """What a rendered module is, in words (for the compile notice)."""
    return _DESCRIPTIONS.get(module_name, module_name)


def kernel_folder() -> Path:
    """Where rendered kernels are kept (inside the numba cache of this source)."""
    return Path(_jit_cache.CACHE_DIR) / "kernels"


def _part(name: str) -> str:
    """A plant or controller name as part of a file name (a user's module path: its
    dots become double underscores)."""
    return name.replace(".", "__").replace("-", "_")


def step_key(plant: str, rhs: str, tableau: ButcherTableau) -> str:
    """File-name key of a step module; ``generic`` for a tableau that is not built in."""
    method = tableau.name if TABLEAUS.get(tableau.name) is tableau else "generic"
    return f"step_{_part(plant)}_{rhs}_{method}".replace("-", "_")


def kernel_key(plant: str, rhs: str, controller: str, tableau: ButcherTableau) -> str:
    """File-name key of a kernel; ``generic`` for a tableau that is not built in."""
    method = tableau.name if TABLEAUS.get(tableau.name) is tableau else "generic"
    return f"{_part(plant)}_{rhs}_{_part(controller)}_{method}".replace("-", "_")


def external_sources(*modules: str) -> str:
    """A comment line fingerprinting the source of every module given that is not
    pamsim's own (a user's plant or controller), for the rendered text: an edit to
    one renders the kernel anew, and numba, finding its file changed, compiles it
    again (pamsim's own sources key the whole cache folder instead). Modules those
    import are not followed: what a kernel compiles from a user's helper module is
    theirs to keep in step (the docs say so)."""
    import hashlib
    import importlib.util

    parts = []
    for name in modules:
        if name.startswith("pamsim."):
            continue
        spec = importlib.util.find_spec(name)
        origin = getattr(spec, "origin", None)
        if origin is None or not os.path.isfile(origin):
            raise ValueError(f"cannot find the source of module {name!r} (a plant or a "
                             "controller must be a module importable from a file)")
        digest = hashlib.sha256(Path(origin).read_bytes()).hexdigest()[:16]
        parts.append(f"{name}={digest}")
    return f"# external sources: {' '.join(parts)}\n" if parts else ""


def _write_if_changed(path: Path, text: str) -> None:
    """Write ``text`` atomically, leaving an identical file (and so numba's cache) alone."""
    if path.exists() and path.read_text(encoding="utf-8") == text:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(handle, "w", encoding="utf-8") as file:
        file.write(text)
    os.replace(temporary, path)


def kernel(plant: str, rhs: str, controller: str, tableau: ButcherTableau) -> types.ModuleType:
    """The kernel module (``run_loop``, ``run_batch``, ``control_instant``) of a combination.

    Parameters
    ----------
    plant : str
        Plant module under :mod:`pamsim.plants` (``"knee"``), or the import path of a
        user's plant module (see the docs' "Write your own plant and controller").
    rhs : str
        Name of the plant's right-hand side to step (specialised to a flow law).
    controller : str
        Controller module under :mod:`pamsim.controllers` (``"pid"``, ``"table"``, ...),
        or the import path of a user's controller module.
    tableau : ButcherTableau
        A built-in tableau is written into the stepper; any other runs on the
        generic stepper, which reads it from arrays.
    """
    key = kernel_key(plant, rhs, controller, tableau)
    if key in _LOADED:
        return _LOADED[key]
    builtin = TABLEAUS.get(tableau.name) is tableau
    stepping = step_key(plant, rhs, tableau)
    method = f"the {tableau.name} tableau" if builtin else "a tableau given as arrays"
    plant_path = module_path(plant, "pamsim.plants")
    controller_path = module_path(controller, "pamsim.controllers")
    if stepping not in _LOADED:
        _DESCRIPTIONS[f"pamsim._kernels.{stepping}"] = (
            f"the {plant} plant's step ({rhs}, {method})")
        _LOADED[stepping] = _load(stepping, external_sources(plant_path) + render_step(
            plant, rhs, tableau if builtin else None))
    kind = getattr(sys.modules.get(controller_path), "KIND", controller)
    _DESCRIPTIONS[f"pamsim._kernels.{key}"] = (
        f"the {plant} loop with the {kind} controller ({rhs}, {method})")
    module = _load(key, external_sources(plant_path, controller_path) + render_kernel(
        plant, rhs, controller, _LOADED[stepping].__name__))
    _LOADED[key] = module
    return module


def outputs_along(plant, states, commands, p):
    """A plant's outputs along a trajectory (its ``outputs_along``), compiled with the laws
    of the run's variant where the plant specialises ``outputs_into`` (``VARIANTS`` and
    ``SPECIALISED``: the knee), so that the outputs of a run compile no law its step
    does not.

    Parameters
    ----------
    plant : module
        The plant module.
    states, commands, p
        As the plant's ``outputs_along`` takes them.
    """
    if "outputs_into" not in getattr(plant, "SPECIALISED", ()):
        return plant.outputs_along(states, commands, p)
    rhs = plant.RHS_BY_LAW[plant.flow_law_name(p)]
    name = plant.__name__.removeprefix("pamsim.plants.")
    key = f"outputs_{_part(name)}_{rhs}"
    if key not in _LOADED:
        _DESCRIPTIONS[f"pamsim._kernels.{key}"] = f"the {name} plant's outputs ({rhs})"
        _LOADED[key] = _load(key, external_sources(plant.__name__)
                             + render_outputs(name, rhs))
    return plant.outputs_along(states, commands, p, rows=_LOADED[key].outputs_rows)


def _load(key: str, text: str) -> types.ModuleType:
    """Write a rendered module into the kernel folder (if changed) and import it."""
    folder = kernel_folder()
    fresh = not folder.exists()
    path = folder / f"{key}.py"
    _write_if_changed(path, text)
    if fresh:  # a new source: the folders of sources long unused go
        _jit_cache.prune_stale()
    if not _LOADED:
        _jit_cache.mark_used()
    name = f"pamsim._kernels.{key}"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module
