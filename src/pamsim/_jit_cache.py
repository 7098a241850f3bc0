"""Where numba keeps pamsim's compiled kernels, keyed by everything they are compiled from.

Numba's on-disk cache checks only the file of each compiled function, not the
functions it calls nor the constants it reads: after an edit to a law, or to the
field order of a parameter set (from which the packed layouts, frozen into the
kernels as constants, are generated), a kernel would load stale machine code.
pamsim therefore caches under a folder named by a hash of (:func:`source_hash`):

- every module of the package that compiled code reads: the modules that use
  ``njit``, the engine, the plants and the controllers bound into kernels, and
  every pamsim module these import, followed through their imports (the
  parameter sets, the layouts, the laws, the units);
- the versions of Python, numba, llvmlite and numpy;
- the CPU that the code is compiled for (its name and features, as LLVM sees
  them, and ``NUMBA_CPU_NAME`` / ``NUMBA_CPU_FEATURES`` if set).

So any change to what a kernel is compiled from starts a fresh cache, while edits
elsewhere (the command line, the plots, the page) keep it. ``NUMBA_CACHE_DIR``, if
set, is the parent of that folder. The key is computed on first use (when numba
is first asked to cache a pamsim function), so ``import pamsim`` costs nothing.

Each source leaves a folder behind when pamsim is upgraded or edited; the first
kernel rendered into a new folder removes the folders beside it that no kernel has
been loaded from for :data:`STALE_DAYS` days (:func:`prune_stale`). A removed
folder only costs a compilation, should that source run again.

The folder applies to pamsim's own functions only: pamsim adds a cache locator
to numba that answers for files inside the pamsim package and leaves every other
function (yours) to numba's usual locators; numba's global ``config.CACHE_DIR``
is not touched. The locator is installed when numba's caching module loads (or at
once, if numba is already imported), so ``import pamsim`` does not import numba.
"""
from __future__ import annotations

import functools
import hashlib
import importlib.abc
import importlib.util
import os
import platform
import re
import sys
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent
_CACHING = "numba.core.caching"
#: Folders of the package whose every module a kernel may bind (besides ``njit`` users).
KERNEL_ROOTS = ("engine", "plants", "controllers")


def _module_file(package: Path, name: str) -> Path | None:
    """The file of module ``pamsim.<name>`` (a module or a package) in ``package``."""
    parts = name.split(".") if name else []
    base = package.joinpath(*parts)
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


#: A module-level import statement (``from`` with a parenthesised list over lines, or
#: ``import``), at the start of a line: what runs when the module is imported.
_IMPORT = re.compile(rb"^(?:from[ \t]+(\.*[\w.]*)[ \t]+import[ \t]+(\([^)]*\)|[^\n#;]*)"
                     rb"|import[ \t]+([^\n#;]*))", re.MULTILINE)


def _names(listing: bytes) -> list[str]:
    text = listing.decode("utf-8", "replace").strip("()")
    return [part.split()[0] for part in text.replace("\\\n", " ").split(",") if part.split()]


def _imported(package: Path, path: Path) -> set[Path]:
    """The pamsim modules a file imports at module level (and in a docstring's example
    that starts a line: more is harmless), and for ``from pamsim.x import y`` the
    submodule ``y`` where there is one.

    Only module-level imports can change what compiled code reads: numba freezes
    module globals, which module-level code defines, and an ``njit`` function cannot
    import. An import inside a function runs later, and what it computes reaches a
    kernel only as an argument. pamsim writes its module-level imports at the start
    of a line (a test checks it), so they are read as text, not parsed: this runs at
    each first kernel of a process."""
    here = path.relative_to(package).with_suffix("").parts[:-1]  # the module's package
    names: set[str] = set()
    for match in _IMPORT.finditer(path.read_bytes()):
        source, listing, plain = match.groups()
        if plain is not None:
            names.update(_names(plain))
            continue
        source = source.decode()
        level = len(source) - len(source.lstrip("."))
        if level:
            base = ".".join(("pamsim",) + here[:len(here) - level + 1])
            module = f"{base}.{source[level:]}" if source[level:] else base
        else:
            module = source
        names.add(module)
        names.update(f"{module}.{name}" for name in _names(listing))
    files = set()
    for name in names:
        if name.startswith("pamsim."):
            found = _module_file(package, name[len("pamsim."):])
            if found is not None:
                files.add(found)
    return files


def compiled_sources(package: Path = _PACKAGE) -> list[Path]:
    """The modules compiled code reads: ``njit`` users, :data:`KERNEL_ROOTS`, and every
    pamsim module they import, transitively; sorted."""
    todo = [path for path in package.rglob("*.py")
            if b"njit" in path.read_bytes()
            or path.relative_to(package).parts[0] in KERNEL_ROOTS]
    todo.append(package / "_jit_cache.py")
    seen: set[Path] = set()
    while todo:
        path = todo.pop()
        if path in seen:
            continue
        seen.add(path)
        todo.extend(_imported(package, path) - seen)
    return sorted(seen)


def _versions() -> str:
    from importlib.metadata import PackageNotFoundError, version

    found = [platform.python_implementation(), platform.python_version(), platform.machine()]
    for name in ("numba", "llvmlite", "numpy"):
        try:
            found.append(f"{name}={version(name)}")
        except PackageNotFoundError:  # pragma: no cover - dependencies
            found.append(f"{name}=unknown")
    return " ".join(found)


def cpu_target() -> str:
    """The CPU compiled code is built for: LLVM's host name and features, and numba's
    overrides (``NUMBA_CPU_NAME``, ``NUMBA_CPU_FEATURES``) where set."""
    overrides = f"{os.environ.get('NUMBA_CPU_NAME', '')}|{os.environ.get('NUMBA_CPU_FEATURES', '')}"
    try:
        from llvmlite import binding

        host = f"{binding.get_host_cpu_name()}|{binding.get_host_cpu_features().flatten()}"
    except Exception:  # pragma: no cover - llvmlite without these queries
        host = platform.processor()
    return f"{host}|{overrides}"


def source_hash(package: Path = _PACKAGE, target: str | None = None) -> str:
    """Hash of what pamsim's kernels are compiled from (see the module docstring)."""
    digest = hashlib.sha256(_versions().encode())
    digest.update((cpu_target() if target is None else target).encode())
    for path in compiled_sources(package):
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cache_folder() -> Path:
    """The folder of pamsim's kernels for this source."""
    parent = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(Path.home(), ".cache"), "pamsim")
    return Path(parent) / f"numba-{source_hash()}"


@functools.cache
def cache_dir() -> Path:
    """:func:`cache_folder`, computed once per process on first use."""
    return cache_folder()


def __getattr__(name: str):
    if name == "CACHE_DIR":  # computed on first use, not at import
        return cache_dir()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: Days after which another source's kernel folder counts as stale.
STALE_DAYS = 30
#: File in a kernel folder whose modification time says when it was last used.
USED_MARK = ".used"


def mark_used(folder: Path | None = None) -> None:
    """Record that ``folder`` (default: this source's) served a kernel now."""
    folder = Path(cache_dir() if folder is None else folder)
    try:
        (folder / USED_MARK).touch()
    except OSError:  # a read-only cache still serves
        pass


def prune_stale(folder: Path | None = None, days: float = STALE_DAYS) -> list[Path]:
    """Remove the ``numba-*`` folders beside ``folder`` (default: this source's) not used
    for ``days`` days; returns those removed. Folders that cannot be removed are left."""
    import shutil
    import time

    folder = Path(cache_dir() if folder is None else folder)
    limit = time.time() - days * 86400.0
    removed = []
    try:
        siblings = [f for f in folder.parent.glob("numba-*") if f.is_dir() and f != folder]
    except OSError:
        return removed
    for other in siblings:
        try:
            mark = other / USED_MARK
            used = (mark if mark.exists() else other).stat().st_mtime
            if used < limit:
                shutil.rmtree(other)
                removed.append(other)
        except OSError:
            continue
    return removed


def in_package(py_file: str) -> bool:
    """Whether a source file is one of pamsim's."""
    try:
        return Path(py_file).resolve().is_relative_to(_PACKAGE)
    except (OSError, ValueError):
        return False


def install(caching) -> bool:
    """Put pamsim's locator first among numba's cache locators; False if numba's internals
    differ from what it expects (then the process-wide CACHE_DIR is set instead)."""
    try:
        impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl
        mixin, base = caching._SourceFileBackedLocatorMixin, caching._CacheLocator
        classes = impl._locator_classes
    except AttributeError:  # pragma: no cover - a numba without these internals
        import numba

        numba.config.CACHE_DIR = str(cache_dir())
        return False
    if any(getattr(c, "pamsim_locator", False) for c in classes):
        return True

    class PamsimCacheLocator(mixin, base):
        """Caches pamsim's functions under :data:`CACHE_DIR`; declines every other file."""

        pamsim_locator = True

        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = os.path.join(str(cache_dir()),
                                            self.get_suitable_cache_subpath(py_file))

        def get_cache_path(self):
            return self._cache_path

        @classmethod
        def from_function(cls, py_func, py_file):
            if not in_package(py_file):
                return None
            return super().from_function(py_func, py_file)

    classes.insert(0, PamsimCacheLocator)
    return True


class _InstallAfterCaching(importlib.abc.MetaPathFinder):
    """Runs :func:`install` right after numba's caching module is executed (one shot)."""

    def find_spec(self, fullname, path, target=None):
        if fullname != _CACHING:
            return None
        if self in sys.meta_path:
            sys.meta_path.remove(self)
        spec = importlib.util.find_spec(fullname)
        if spec is None or spec.loader is None:
            return spec
        loader, execute = spec.loader, spec.loader.exec_module

        def exec_module(module):
            execute(module)
            install(module)

        loader.exec_module = exec_module
        return spec


def configure() -> None:
    """Make numba cache pamsim's functions in :func:`cache_dir`; call before any @njit."""
    if _CACHING in sys.modules:
        install(sys.modules[_CACHING])
    elif not any(isinstance(f, _InstallAfterCaching) for f in sys.meta_path):
        sys.meta_path.insert(0, _InstallAfterCaching())


configure()
