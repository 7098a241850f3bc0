"""Atomic file output: a file is written completely under a temporary name, then moved.

An interrupted run leaves either the old file or the new one, never half of one.
"""
from __future__ import annotations

import os
import re
import tempfile
from collections.abc import Callable
from pathlib import Path


def atomic_write(path: str | os.PathLike, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp_path)`` then move ``tmp_path`` onto ``path`` in one rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual mode
    try:
        write(tmp_path)
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


#: A label that names a file: a letter or digit, then letters, digits, ``_``, ``.``,
#: ``+`` or ``-``, at most 64 characters. No separator, no leading dot, no ``..``.
SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,63}")
SAFE_NAME_RULE = ("a letter or digit, then up to 63 letters, digits, '_', '.', '+' or '-' "
                  "(no '/', no '..', no spaces)")


def name_problem(name: object) -> str | None:
    """Why ``name`` cannot name a file pamsim writes, or None when it can."""
    if not isinstance(name, str) or SAFE_NAME.fullmatch(name) is None or ".." in name:
        from pamsim.config_io import shown

        return f"{shown(name)} cannot name a file: use {SAFE_NAME_RULE}"
    return None


def inside(folder: str | os.PathLike, *parts: str) -> Path:
    """``folder / parts...``, refused unless it lies inside ``folder`` (links resolved).

    Every output path built from user text goes through here, after its parts passed
    :func:`name_problem`: a second line of defence against a write outside ``--out``.
    """
    root = Path(folder).resolve()
    path = root.joinpath(*parts).resolve()
    if path == root or not path.is_relative_to(root):
        raise ValueError(f"refusing to write {root.joinpath(*parts)}: not inside {folder}")
    return path
