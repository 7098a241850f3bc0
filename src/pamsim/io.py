"""Files in and out: atomic output, safe names, JSON without non-finite numbers, CSV rows.

An interrupted run leaves either the old file or the new one, never half of one: a file
is written completely under a hidden temporary name in its own folder
(``.<name>.<pid>-<random>.part``), then moved onto its name in one rename. The temporary
file is removed on any error and on an interruption (Ctrl-C); one left by a process that
was killed (``SIGKILL``, a power cut) is removed by :func:`remove_partial_files` when the
next command writes into that folder. A write that fails (a full disk, a read-only
folder) raises :class:`OutputError`, which names the file.
"""
from __future__ import annotations

import contextlib
import csv
import errno as _errno
import json
import math
import os
import re
import secrets
from collections.abc import Callable, Iterator
from pathlib import Path

#: Hidden temporary file of :func:`atomic_write`: ``.<name>.<pid>-<8 characters>.part``
#: (files of older pamsim versions, ``.<name>.<8 characters>.part``, have no pid).
PARTIAL_FILE = re.compile(r"\.(?P<name>.+)\.(?:(?P<pid>[0-9]{1,10})-)?[a-z0-9_]{8}\.part")
_TOKEN_CHARACTERS = "abcdefghijklmnopqrstuvwxyz0123456789_"
_HINTS = {
    _errno.ENOSPC: "the disk is full: free some space and run the command again",
    _errno.EROFS: "the folder is on a read-only file system: write to another folder",
    _errno.EACCES: "no permission to write there: write to another folder",
}
if hasattr(_errno, "EDQUOT"):  # not on every system
    _HINTS[_errno.EDQUOT] = "the disk quota is used up: free some space and run the command again"


class OutputError(OSError):
    """A file pamsim writes could not be written.

    An :class:`OSError` whose ``errno`` and ``strerror`` are those of the failed system
    call and whose ``filename`` is the file being written (not its temporary name); the
    message names the file and says that it was left unchanged.
    """

    def __str__(self) -> str:
        hint = _HINTS.get(self.errno)
        return (f"cannot write {self.filename}: {self.strerror}"
                + (f" ({hint})" if hint else "") + f"; {self.filename} is unchanged")


def _output_error(error: OSError, path: Path) -> OutputError:
    reason = error.strerror or str(error) or type(error).__name__
    return OutputError(error.errno, reason, str(path))


def _partial_path(path: Path) -> Path:
    token = "".join(secrets.choice(_TOKEN_CHARACTERS) for _ in range(8))
    return path.parent / f".{path.name}.{os.getpid()}-{token}.part"


def atomic_write(path: str | os.PathLike, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp_path)`` then move ``tmp_path`` onto ``path`` in one rename.

    ``tmp_path`` is an empty file in ``path``'s folder, with the mode a new file gets
    (``0o666`` less the umask). It is removed on any exception, ``KeyboardInterrupt``
    included, wherever it arrives: its name is chosen before the file is created.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    OutputError
        If the folder cannot be made or the file cannot be written (``errno`` kept: a
        full disk is ``errno.ENOSPC``); ``path`` is left as it was.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise _output_error(error, path) from error
    tmp_path = None
    try:
        for _ in range(100):
            tmp_path = _partial_path(path)
            try:
                os.close(os.open(tmp_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
                break
            except FileExistsError:
                tmp_path = None  # another writer's name: leave that file alone
        else:
            raise FileExistsError(_errno.EEXIST, "no free temporary name", str(path))
        write(tmp_path)
        os.replace(tmp_path, path)
    except BaseException as error:
        if tmp_path is not None:
            with contextlib.suppress(OSError):
                tmp_path.unlink(missing_ok=True)
        if isinstance(error, OSError) and not isinstance(error, OutputError):
            raise _output_error(error, path) from error
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def remove_partial_files(folder: str | os.PathLike) -> list[Path]:
    """Remove the temporary files an interrupted :func:`atomic_write` left in ``folder``.

    Only hidden files of pamsim's own pattern (:data:`PARTIAL_FILE`) directly in
    ``folder`` are removed, and only those whose writing process is gone (on POSIX
    systems; elsewhere every one but this process's): a command writing into the same
    folder at the same time keeps its file, and so does this process. Nothing happens
    if ``folder`` is not a folder.

    Returns
    -------
    list of pathlib.Path
        The files removed.
    """
    folder = Path(folder)
    removed: list[Path] = []
    try:
        entries = list(os.scandir(folder))
    except OSError:  # missing, not a folder, unreadable: nothing of ours to remove
        return removed
    for entry in entries:
        match = PARTIAL_FILE.fullmatch(entry.name)
        if match is None:
            continue
        try:
            if not entry.is_file(follow_symlinks=False):
                continue
        except OSError:
            continue
        pid = match["pid"]
        if pid is not None and _process_alive(int(pid)):
            continue
        path = Path(entry.path)
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
            removed.append(path)
    return removed


def _process_alive(pid: int) -> bool:
    """Whether process ``pid`` runs: this one does; others are known on POSIX only (False
    elsewhere)."""
    if pid == os.getpid():
        return True
    if os.name != "posix" or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True  # someone else's process
    return True


def _finite_tree(value, path: str, replaced: dict, default):
    """``value`` with every non-finite float replaced by None (``replaced[path]`` says what
    it was), numpy scalars as Python numbers, tuples as lists."""
    if isinstance(value, bool) or value is None or isinstance(value, (str, int)):
        return value
    if isinstance(value, float):  # numpy.float64 too
        if math.isfinite(value):
            return float(value)
        replaced[path or "(the document)"] = ("NaN" if math.isnan(value) else
                                              "Infinity" if value > 0 else "-Infinity")
        return None
    if isinstance(value, dict):
        return {key: _finite_tree(item, f"{path}.{key}" if path else str(key), replaced,
                                  default)
                for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_tree(item, f"{path}[{i}]", replaced, default)
                for i, item in enumerate(value)]
    if type(value).__module__ == "numpy" and getattr(value, "ndim", 1) == 0:  # a scalar
        return _finite_tree(value.item(), path, replaced, default)
    if default is not None:
        return _finite_tree(default(value), path, replaced, default)
    return value  # json.dumps says what it cannot write


def json_text(document, *, nulls: bool = True, indent: int | None = 2, default=None,
              where: str = "JSON document") -> str:
    """``document`` as strict JSON text (RFC 8259), ending in a newline.

    JSON has no NaN or infinity, and strict parsers refuse the ``NaN`` / ``Infinity``
    that :func:`json.dumps` writes by default. Here no non-finite number is written:

    - with ``nulls`` (results: metrics, fits, summaries), each becomes ``null``, and a
      top-level ``"non_finite"`` object (a document that is an object) names each such
      field and what it was, e.g. ``{"rmse_deg": "Infinity"}``;
    - without (definitions read back, such as a sweep's ``sweep.json``), the first one
      is refused.

    The text is made with ``allow_nan=False``, so nothing non-finite slips through.

    Parameters
    ----------
    document : dict, list or scalar
        What to write; numpy scalars are written as numbers, tuples as lists.
    nulls : bool
        Write non-finite numbers as null (True) or refuse them (False).
    indent : int or None
        As :func:`json.dumps`.
    default : callable, optional
        Turns an object JSON cannot hold into one it can (as :func:`json.dumps`).
    where : str
        What the document is, for the message (e.g. the file).

    Raises
    ------
    ValueError
        Without ``nulls``, for a non-finite number: names ``where`` and the field.
    """
    replaced: dict[str, str] = {}
    tree = _finite_tree(document, "", replaced, default)
    if replaced and not nulls:
        field, value = next(iter(replaced.items()))
        raise ValueError(f"{where}: {field} is {value}, not a finite number; JSON cannot hold "
                         "it and this document must not lose it")
    if replaced and isinstance(tree, dict):
        tree["non_finite"] = replaced
    return json.dumps(tree, indent=indent, allow_nan=False) + "\n"


def csv_rows(text: str, where: str) -> Iterator[tuple[int, list[str]]]:
    """The rows of CSV ``text`` with the line each starts on (the first line is 1).

    Blank lines give empty rows. The field size limit of :mod:`csv` is kept (131,072
    characters unless raised): a longer field is no number, most often a quote opened
    and never closed, which swallowed the lines after it.

    Raises
    ------
    ValueError
        If :mod:`csv` cannot read a row (a field over the limit, or another
        :class:`csv.Error`): the message starts with ``where`` and names the line.
    """
    reader = csv.reader(text.splitlines())
    while True:
        start = reader.line_num + 1
        try:
            row = next(reader)
        except StopIteration:
            return
        except csv.Error as error:
            if "field limit" in str(error):
                spans = (f" (the row runs on to line {reader.line_num}: a quote opened there "
                         "and never closed?)" if reader.line_num > start else "")
                raise ValueError(
                    f"{where}, line {start}: a field longer than {csv.field_size_limit():,} "
                    "characters, the most pamsim reads in one CSV field (a table of "
                    f"measurements holds numbers and short labels){spans}") from None
            raise ValueError(f"{where}, line {start}: not readable as CSV ({error})") from None
        yield start, row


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


def check_out_folder(out: str) -> None:
    """Refuse an ``--out`` that cannot be a folder, before any work is done.

    Raises
    ------
    ValueError
        If ``out`` is an existing file, lies under a file, or its nearest existing
        folder cannot be written to; the message names ``--out``.
    """
    if "\x00" in out:
        raise ValueError("--out: the path contains a NUL character")
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise ValueError(f"--out {out}: exists and is not a folder; give a folder (created if "
                         "missing)")
    parent = path
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise ValueError(f"--out {out}: {parent} is a file, so the folder cannot be created")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"--out {out}: cannot write in {parent}")
