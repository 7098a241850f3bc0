"""The compiled-kernel cache folder follows what kernels are compiled from, and nothing else."""
from pathlib import Path

import pytest

from pamsim import _jit_cache


def _toy_package(root: Path) -> Path:
    """A package laid out as pamsim: a kernel root, a parameter set it imports (no
    njit), a module only the command line imports."""
    package = root / "pamsim"
    for folder in ("engine", "params", "cli"):
        (package / folder).mkdir(parents=True)
        (package / folder / "__init__.py").write_text("")
    (package / "_jit_cache.py").write_text("")
    (package / "engine" / "loop.py").write_text(
        "from numba import njit\n\nfrom pamsim.params import (\n    knee,\n)\n"
        "SLOT = knee.FIELDS.index('b')\n@njit\ndef f(p):\n    return p[SLOT]\n")
    (package / "params" / "knee.py").write_text("FIELDS = ('a', 'b')\n")
    (package / "cli" / "main.py").write_text("from pamsim.engine import loop\nprint('hi')\n")
    return package


def test_the_key_covers_what_kernels_import_and_not_the_command_line(tmp_path):
    package = _toy_package(tmp_path)
    sources = {p.relative_to(package).as_posix() for p in _jit_cache.compiled_sources(package)}
    assert {"engine/loop.py", "params/__init__.py", "params/knee.py"} <= sources
    assert "cli/main.py" not in sources
    first = _jit_cache.source_hash(package, target="cpu")
    (package / "cli" / "main.py").write_text("from pamsim.engine import loop\nprint('hello')\n")
    assert _jit_cache.source_hash(package, target="cpu") == first  # nothing compiled changed
    (package / "params" / "knee.py").write_text("FIELDS = ('b', 'a')\n")  # a reordered layout
    assert _jit_cache.source_hash(package, target="cpu") != first
    assert _jit_cache.source_hash(package, target="another cpu") != \
        _jit_cache.source_hash(package, target="cpu")


def test_the_packages_own_layouts_are_in_the_key():
    sources = {p.relative_to(_jit_cache._PACKAGE).as_posix()
               for p in _jit_cache.compiled_sources()}
    assert {"params/knee.py", "params/base.py", "plants/layout.py", "plants/knee.py",
            "engine/loop.py", "engine/codegen.py", "controllers/pid.py", "laws/flow.py",
            "units.py"} <= sources
    assert not any(s.startswith(("cli/", "app/", "plots/")) for s in sources)


def test_every_module_level_import_of_pamsim_starts_a_line():
    """The key reads module-level imports as the lines that start with them: none may sit
    in a module-level if, try or with block, where that reading would miss it."""
    import ast

    def nested_imports(statements, top=True):
        for node in statements:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                continue
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                continue  # never runs
            if isinstance(node, (ast.Import, ast.ImportFrom)) and not top:
                yield node
            for field in ("body", "orelse", "finalbody", "handlers"):
                yield from nested_imports(getattr(node, field, []) or [], top=False)

    found = []
    for path in sorted(_jit_cache._PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_bytes())
        for node in nested_imports(tree.body):
            names = [node.module or ""] if isinstance(node, ast.ImportFrom) else \
                [a.name for a in node.names]
            if getattr(node, "level", 0) or any(n.startswith("pamsim") for n in names):
                found.append(f"{path.relative_to(_jit_cache._PACKAGE)}:{node.lineno}")
    assert found == []


@pytest.mark.slow
def test_reordered_parameter_fields_get_a_new_cache_and_the_right_answer(tmp_path):
    """Two fields of a parameter set swapped (physically nothing) in a copy of the package:
    the copy's kernels are keyed anew, so the run that shares this process's kernel cache
    still gives the sine run's NRMSE (a stale kernel read its packed slots swapped)."""
    import os
    import re
    import shutil
    import subprocess
    import sys

    copy = tmp_path / "src" / "pamsim"
    shutil.copytree(_jit_cache._PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    knee = copy / "params" / "knee.py"
    text = knee.read_text(encoding="utf-8")
    fields = re.findall(r"^    (viscous_friction_Ns|coulomb_friction_N): .*$", text, re.MULTILINE)
    assert len(fields) == 2
    first, second = (re.search(rf"^    {name}: .*?(?=^    \w+: |^\S|^$)", text,
                               re.MULTILINE | re.DOTALL) for name in fields)
    swapped = (text[:first.start()] + second.group(0) + text[first.end():second.start()]
               + first.group(0) + text[second.end():])
    knee.write_text(swapped, encoding="utf-8")
    assert _jit_cache.source_hash(copy) != _jit_cache.source_hash()

    from pamsim import KneeParams, PIDParams, SineReference, simulate

    here = simulate(KneeParams(), PIDParams(), SineReference(), duration=2.0).metrics()
    script = ("from pamsim import KneeParams, PIDParams, SineReference, simulate, _jit_cache\n"
              "r = simulate(KneeParams(), PIDParams(), SineReference(), duration=2.0)\n"
              "print(_jit_cache.__file__, r.metrics().nrmse_pct)\n")
    env = {**os.environ, "PYTHONPATH": str(copy.parent),
           "NUMBA_CACHE_DIR": str(_jit_cache.cache_dir().parent)}
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                         text=True, timeout=600, check=True).stdout.split()
    assert Path(out[0]).is_relative_to(copy)
    assert abs(float(out[1]) - here.nrmse_pct) < 1e-9


def test_pamsim_functions_cache_in_its_folder_and_others_do_not(tmp_path):
    """pamsim's locator answers for pamsim's files only; numba's global setting is untouched."""
    import importlib.util

    import numba

    from pamsim.plants.knee import rhs_into

    assert numba.config.CACHE_DIR != str(_jit_cache.CACHE_DIR)  # not set for the process
    assert _jit_cache.CACHE_DIR.name == f"numba-{_jit_cache.source_hash()}"
    assert _jit_cache.CACHE_DIR == _jit_cache.cache_dir()  # computed once
    assert Path(rhs_into._cache._cache_path).is_relative_to(_jit_cache.CACHE_DIR)
    # a user's function, in a file outside the package, is cached by numba's usual locators
    source = tmp_path / "users_module.py"
    source.write_text("from numba import njit\n@njit(cache=True)\ndef twice(x):\n"
                      "    return 2 * x\n")
    spec = importlib.util.spec_from_file_location("users_module", source)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.twice(2) == 4
    path = Path(module.twice._cache._cache_path)
    assert not path.is_relative_to(_jit_cache.CACHE_DIR)


def test_stale_folders_of_other_sources_are_pruned(tmp_path):
    import os
    import time

    current = tmp_path / "numba-current"
    old_unused = tmp_path / "numba-0000000000000000"   # used 40 days ago
    recent = tmp_path / "numba-1111111111111111"       # made long ago, used yesterday
    unmarked_old = tmp_path / "numba-2222222222222222"  # never marked, made 40 days ago
    other = tmp_path / "not-a-cache"
    for folder in (current, old_unused, recent, unmarked_old, other):
        (folder / "kernels").mkdir(parents=True)
    day = 86400.0
    now = time.time()
    for folder in (old_unused, recent):
        _jit_cache.mark_used(folder)
    os.utime(old_unused / _jit_cache.USED_MARK, (now - 40 * day, now - 40 * day))
    os.utime(recent / _jit_cache.USED_MARK, (now - 1 * day, now - 1 * day))
    os.utime(recent, (now - 90 * day, now - 90 * day))
    os.utime(unmarked_old, (now - 40 * day, now - 40 * day))
    os.utime(other, (now - 400 * day, now - 400 * day))
    os.utime(current, (now - 400 * day, now - 400 * day))

    removed = _jit_cache.prune_stale(current, days=30)

    assert sorted(removed) == sorted([old_unused, unmarked_old])
    assert current.exists() and recent.exists() and other.exists()
    assert not old_unused.exists() and not unmarked_old.exists()
