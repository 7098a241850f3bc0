"""The sweep folder: ``sweep.json``, the ``results.csv`` appended chunk by chunk, the lock.

Every append is flushed and fsync'ed; a rerun scans the results, drops an incomplete last
row and knows which runs are done (:func:`completed_runs`).
"""
from __future__ import annotations

import csv
import dataclasses
import io as _io
import json
import math
import os
import typing
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from pamsim.config_io import shorten
from pamsim.io import atomic_write_text, json_text
from pamsim.run.batch import METRIC_NAMES
from pamsim.studies.sweep.spec import SWEEP_FORMAT, Sweep

SPEC_FILE, RESULTS_FILE, SUMMARY_FILE, FIGURE_FILE = (
    "sweep.json", "results.csv", "summary.json", "nrmse.png")
#: Columns after the parameters': Table II's metrics, the air drawn from the supply [NL,
#: ISO 8778] and the share of control instants with a valve command at its limit [%] (as
#: ``pamsim compare`` counts them), whether the loop oscillated
#: (:func:`pamsim.checks.diagnostics.oscillation`, as ``pamsim run`` reports it; empty when the
#: run is too short to judge), then ``failed`` and ``message``.
TAIL_COLUMNS = (*METRIC_NAMES, "air_use_NL", "valve_saturation_pct", "oscillating", "failed",
                "message")
#: Where ``failed`` sits in a row of :func:`~pamsim.studies.sweep.run.run_chunk`.
FAILED_INDEX = 1 + TAIL_COLUMNS.index("failed")
#: The tail of a results file of pamsim before air use, saturation and oscillation.
_EARLIER_TAIL = (*METRIC_NAMES, "failed", "message")


# --------------------------------------------------------------------------- the results file


def _header(sweep: Sweep) -> list[str]:
    """The results file's columns; a plant scenario's metrics carry its unit
    (:attr:`Sweep.metric_names`)."""
    return ["run", *sweep.names, *sweep.metric_names, *TAIL_COLUMNS[len(METRIC_NAMES):]]


def _csv_text(rows: Iterable[list]) -> str:
    buffer = _io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    for row in rows:
        writer.writerow(row)
    return buffer.getvalue()


def _cell(value) -> Any:
    if isinstance(value, float) and math.isnan(value):
        return ""
    return value


@dataclasses.dataclass(frozen=True)
class _Scan:
    done: set
    good_end: int
    size: int
    header_ok: bool


def _scan_results(path: Path, sweep: Sweep) -> _Scan:
    """Runs already in ``results.csv`` and where its last complete row ends (read only).

    Only an unterminated or unreadable tail (the trace of an interrupted append) is
    tolerated; a bad row followed by good ones, a foreign header or a repeated run is an
    error.
    """
    header = _csv_text([_header(sweep)]).encode("utf-8")
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return _Scan(set(), 0, 0, False)
    if not data.startswith(header):
        if header.startswith(data):  # empty, or interrupted while writing the header
            return _Scan(set(), 0, len(data), False)
        first = data.split(b"\n", 1)[0].decode("utf-8", "replace")
        earlier = _csv_text([["run", *sweep.names, *_EARLIER_TAIL]]).strip()
        if first.strip() == earlier:
            raise ValueError(f"{path} was written by an earlier pamsim, without the columns "
                             "air_use_NL, valve_saturation_pct and oscillating; it cannot be "
                             "resumed: use another --out folder (its runs are rerun there)")
        raise ValueError(f"{path}: its header ({first}) is not this sweep's "
                         f"({header.decode().strip()}); use another --out folder")
    n_columns, n_runs = len(_header(sweep)), sweep.n_runs
    done: set[int] = set()
    pos = good_end = len(header)
    bad_line = None
    line_number = 1
    while pos < len(data):
        line_number += 1
        end = data.find(b"\n", pos)
        line = data[pos:] if end < 0 else data[pos:end + 1]
        run = _parse_row(line, n_columns, n_runs) if end >= 0 else None
        if run is not None and run in done:
            raise ValueError(f"{path} line {line_number}: run {run} appears twice; this file "
                             "was not written by one sweep: use another --out folder")
        if run is None:
            bad_line = bad_line or line_number
        elif bad_line is not None:
            raise ValueError(f"{path} line {bad_line}: not a row of this sweep, yet complete rows "
                             "follow it; repair or remove the file")
        else:
            done.add(run)
            good_end = end + 1
        pos = len(data) if end < 0 else end + 1
    return _Scan(done, good_end, len(data), True)


def _parse_row(line: bytes, n_columns: int, n_runs: int) -> int | None:
    try:
        fields = next(csv.reader([line.decode("utf-8").rstrip("\n")]))
        run = int(fields[0])
    except (UnicodeDecodeError, StopIteration, ValueError, IndexError, csv.Error):
        return None
    if len(fields) != n_columns or not 0 <= run < n_runs or fields[-2] not in ("True", "False"):
        return None
    return run


def _fsync_folder(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _open_results(path: Path, sweep: Sweep) -> tuple[typing.BinaryIO, set[int], int]:
    """Open ``results.csv`` for appending, repaired: ``(file, runs done, bytes dropped)``."""
    scan = _scan_results(path, sweep)
    created = not path.exists()
    file = open(path, "r+b" if not created else "w+b")
    try:
        dropped = scan.size - scan.good_end
        if dropped:
            file.truncate(scan.good_end)
        file.seek(0, os.SEEK_END)
        if not scan.header_ok:
            file.write(_csv_text([_header(sweep)]).encode("utf-8"))
        file.flush()
        os.fsync(file.fileno())
    except BaseException:
        file.close()
        raise
    if created:
        _fsync_folder(path.parent)
    return file, scan.done, dropped


def _append(file, sweep: Sweep, rows: list[tuple]) -> None:
    table = []
    for run, rmse, mae, nrmse, air, saturation, oscillating, failed, message in sorted(
            rows, key=lambda row: row[0]):
        values = [_cell(v) for v in sweep.overrides(run).values()]
        table.append([run, *values, *(_cell(v) for v in (rmse, mae, nrmse, air, saturation)),
                      "" if oscillating is None else bool(oscillating), bool(failed),
                      message])
    try:
        file.write(_csv_text(table).encode("utf-8"))
        file.flush()
        os.fsync(file.fileno())
    except OSError as error:  # a full disk: name the file, and say what is kept
        name = getattr(file, "name", RESULTS_FILE)
        raise OSError(error.errno, f"cannot append to {name}: {error.strerror or error}; the "
                      "runs written before are kept, and the sweep resumes from them when "
                      "run again", str(name)) from error


def completed_runs(sweep: Sweep, out: str | Path) -> int:
    """How many runs of ``sweep`` the folder ``out`` holds (reads, changes nothing)."""
    try:
        return len(_scan_results(Path(out) / RESULTS_FILE, sweep).done)
    except ValueError:
        return 0


# --------------------------------------------------------------------------- the sweep folder


def _differences(old, new, prefix: str = "") -> list[str]:
    if isinstance(old, dict) and isinstance(new, dict):
        keys = list(old) + [k for k in new if k not in old]
        out = []
        for key in keys:
            out += _differences(old.get(key), new.get(key), f"{prefix}.{key}" if prefix else key)
        return out
    return [] if old == new else [prefix or "the definition"]


def _spec_record(sweep: Sweep) -> dict:
    from pamsim import __version__

    return {"format": SWEEP_FORMAT, "name": sweep.name, "kind": sweep.kind, "runs": sweep.n_runs,
            "definition_hash": sweep.definition_hash, "runs_hash": sweep.runs_hash,
            "pamsim_version": __version__, "numpy_version": np.__version__,
            "columns": _header(sweep),
            "parameters": [p.as_dict() for p in sweep.parameters],
            "definition": sweep.definition}


LOCK_FILE = ".pamsim-sweep.lock"


def _lock_folder(out: Path):
    """Take the folder's lock (a file held with ``flock``), or say who holds it.

    The lock is released when the sweep ends, and by the system when its process dies,
    so an interrupted sweep never leaves a stale lock.

    Raises
    ------
    ValueError
        If another process runs a sweep into ``out``.
    """
    try:
        import fcntl
    except ImportError:  # no flock on this system: run without a lock
        return None
    path = out / LOCK_FILE
    handle = open(path, "a+", encoding="utf-8")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.seek(0)
        holder = handle.read().strip() or "unknown"
        handle.close()
        raise ValueError(f"{out}: another pamsim sweep is running into this folder (process "
                         f"{shorten(holder, 20)}, lock {path}); wait for it to finish, or use "
                         "another --out folder") from None
    handle.seek(0)
    handle.truncate()
    handle.write(f"{os.getpid()}\n")
    handle.flush()
    return handle


def _unlock(handle) -> None:
    if handle is None:
        return
    try:
        import fcntl

        handle.seek(0)
        handle.truncate()
        fcntl.flock(handle, fcntl.LOCK_UN)
    finally:
        handle.close()


def _claim_folder(sweep: Sweep, out: Path) -> None:
    """Write ``sweep.json``, or check that the one there is this sweep's."""
    spec_path = out / SPEC_FILE
    if not spec_path.exists():
        if (out / RESULTS_FILE).exists():
            raise ValueError(f"{out} has a {RESULTS_FILE} but no {SPEC_FILE}: not a pamsim "
                             "sweep folder; use another --out folder")
        atomic_write_text(spec_path, json_text(_spec_record(sweep), nulls=False,
                                               where=str(spec_path)))
        return
    try:
        recorded = json.loads(spec_path.read_text(encoding="utf-8"))
        old_hash, old_runs = recorded["definition_hash"], recorded["runs_hash"]
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise ValueError(f"{spec_path} is unreadable ({error}); use another --out "
                         "folder") from None
    if old_hash != sweep.definition_hash:
        changed = _differences(recorded.get("definition", {}), sweep.definition)
        shown = ", ".join(changed[:6]) + (", ..." if len(changed) > 6 else "")
        raise ValueError(f"{out} holds the results of a different sweep ({SPEC_FILE} differs "
                         f"in: {shown or 'its hash'}); use another --out folder, or delete "
                         f"{out} to start over")
    if old_runs != sweep.runs_hash:
        raise ValueError(f"{out}: the same sweep definition generates different runs here "
                         f"(numpy {np.__version__}; the folder was started with numpy "
                         f"{recorded.get('numpy_version')}); use another --out folder")


__all__ = ["FAILED_INDEX", "FIGURE_FILE", "LOCK_FILE", "RESULTS_FILE", "SPEC_FILE",
           "SUMMARY_FILE", "TAIL_COLUMNS", "completed_runs"]
