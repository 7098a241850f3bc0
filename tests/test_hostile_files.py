"""Hostile files and a hostile machine: CSV fields over the csv module's limit, huge
reference angles, non-finite numbers on their way to JSON, a full disk, and temporary
files left by an interrupted or killed write."""
from __future__ import annotations

import contextlib
import csv
import errno
import io
import json
import math
import os
import signal
import subprocess
import sys
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import pamsim.io as pamsim_io
from pamsim.cli import EXIT_INPUT, main
from pamsim.identify.data import read_force_map
from pamsim.identify.records import parse_column_map, read_mapped_record
from pamsim.identify.timeseries import read_timeseries
from pamsim.io import (
    PARTIAL_FILE,
    OutputError,
    atomic_write,
    atomic_write_text,
    csv_rows,
    json_text,
    remove_partial_files,
)
from pamsim.references import MAX_REFERENCE_DEG, GaitReference, TableReference
from pamsim.scenarios import ConfigError, load_scenario

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
LIMIT = csv.field_size_limit()  # 131072 unless something raised it
HUGE = "1" * (LIMIT + 10)
SHORT = """\
name = "short-sine"
[simulation]
duration_s = 0.5
[reference]
kind = "sine"
"""


def run_cli(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def assert_one_clean_line(err: str, *needles: str) -> None:
    assert err.startswith("pamsim: ") and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1, err
    for needle in needles:
        assert needle in err, (needle, err)


def strict_json(text: str):
    """Parse JSON as a strict (RFC 8259) parser does: NaN and Infinity are refused."""
    def refuse(name):
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def partial_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*") if p.name.endswith(".part"))


# --------------------------------------------------------------------------- CSV field limit


def test_a_field_over_the_limit_is_refused_with_its_line_and_the_limit():
    text = "a,b\n1,2\n3," + HUGE + "\n5,6\n"
    with pytest.raises(ValueError) as info:
        list(csv_rows(text, "table t.csv"))
    message = str(info.value)
    assert message.startswith("table t.csv, line 3: ")
    assert f"{LIMIT:,} characters" in message
    assert csv.field_size_limit() == LIMIT  # the limit is stated, never raised


def test_a_field_at_the_limit_is_read():
    text = "a,b\n1," + "2" * LIMIT + "\n"
    rows = list(csv_rows(text, "t"))
    assert [line for line, _ in rows] == [1, 2]
    assert len(rows[1][1][1]) == LIMIT


def test_an_unclosed_quote_is_named_where_it_opened():
    # The quote on line 3 swallows the following lines until the field passes the limit.
    long_line = "9" * 1000
    lines = ["a,b", "1,2", '3,"4'] + [long_line] * (LIMIT // 1000 + 2)
    with pytest.raises(ValueError) as info:
        list(csv_rows("\n".join(lines) + "\n", "t"))
    message = str(info.value)
    assert message.startswith("t, line 3: ")
    assert "never closed" in message
    reached = int(message.split("runs on to line ")[1].split(":")[0])
    assert 3 < reached <= len(lines)


def test_rows_carry_the_line_they_start_on():
    text = "a,b\n\n# note\n1,2\n"
    assert list(csv_rows(text, "t")) == [(1, ["a", "b"]), (2, []), (3, ["# note"]),
                                          (4, ["1", "2"])]


def _rig_record(tmp_path: Path, huge_line: int) -> Path:
    lines = ["time_s,length_m,pressure_bar_abs"]
    for i in range(6):
        lines.append(f"{0.01 * i:g},0.3,{1.0 + 0.5 * i:g}")
    lines[huge_line - 1] += HUGE
    path = tmp_path / "rig.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


READERS = {
    "force map": lambda path: read_force_map(path),
    "rig record": lambda path: read_timeseries(path, "rig"),
    "knee record": lambda path: read_timeseries(path, "knee"),
    "mapped rig record": lambda path: read_mapped_record(
        path, parse_column_map("time=time_s:s,length=length_m:m"), rest_length=0.3,
        atmospheric_pressure=1.0e5),
}


@pytest.mark.parametrize("reader", READERS)
def test_every_csv_reader_refuses_an_over_long_field_with_file_and_line(tmp_path, reader):
    # Columns of every reader, so that each reads on to the long field.
    lines = ["time_s,length_m,pressure_bar_abs,command,angle_deg,L_m,L_nominal_m,p_gauge_Pa,F_N"]
    lines += [f"{0.01 * i:g},0.3,{1 + i:g},0,{i:g},0.29,0.3,{1e5 * i:g},{10 * i:g}"
              for i in range(6)]
    lines[4] += HUGE
    path = tmp_path / "record.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(ValueError) as info:
        READERS[reader](path)
    message = str(info.value)
    assert str(path) in message and "line 5:" in message, message
    assert f"{LIMIT:,} characters" in message


def test_a_table_reference_with_an_over_long_field_is_refused_as_not_a_number(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("time_s,angle_deg\n0,0\n1," + HUGE + "\n", encoding="utf-8")
    with pytest.raises(ValueError) as info:
        TableReference(file=str(path))
    assert str(path) in str(info.value) and "angle_deg" in str(info.value)
    assert "not a finite number" in str(info.value)


def test_a_gait_file_with_an_over_long_field_is_refused_with_its_line(tmp_path):
    lines = _shipped_gait().splitlines()
    start = lines.index("endheader") + 1  # the column names are on line start + 1
    knee = lines[start].split().index("knee_angle_r")
    fields = lines[start + 3].split()
    fields[knee] = HUGE
    lines[start + 3] = "\t".join(fields)
    path = tmp_path / "walk.mot"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(ValueError) as info:
        GaitReference(file=str(path))
    assert str(path) in str(info.value) and f"line {start + 4}:" in str(info.value)


def test_a_sweep_row_with_an_over_long_field_is_not_a_row_of_the_sweep():
    from pamsim.studies.sweep.store import _parse_row

    # results.csv is repaired from such a row on (it is dropped and its run done again)
    assert _parse_row(b'3,1.0,"' + HUGE.encode() + b'",False,\n', 5, 10) is None


@pytest.fixture(scope="module")
def huge_field_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("huge")
    force_map = folder / "map.csv"
    force_map.write_text("L_m,L_nominal_m,p_gauge_Pa,F_N\n0.3,0.3,1e5," + HUGE + "\n",
                         encoding="utf-8")
    rig = _rig_record(folder, huge_line=4)
    knee = folder / "knee.csv"
    knee.write_text('time_s,command,angle_deg\n0,0,0\n0.1,0,"' + HUGE + "\n",
                    encoding="utf-8")
    return {"map": force_map, "rig": rig, "knee": knee}


@pytest.mark.parametrize("command, data, line", [
    (["fit-static", "{map}", "--radius-mm", "10"], "map", 2),
    (["rig", EXAMPLES / "rig" / "rig_30kg_4bar.toml", "--data", "{rig}"], "rig", 4),
    (["replay", EXAMPLES / "rig" / "rig_30kg_4bar.toml", "--data", "{rig}"], "rig", 4),
    (["fit-dynamic", "--scenario", EXAMPLES / "rig" / "rig_30kg_4bar.toml", "{rig}"], "rig", 4),
    (["fit-dynamic", "--scenario", EXAMPLES / "knee_sine.toml", "{knee}"], "knee", 3),
], ids=["fit-static", "rig", "replay", "fit-dynamic-rig", "fit-dynamic-knee"])
def test_commands_refuse_an_over_long_field_in_one_line(tmp_path, huge_field_files, command,
                                                        data, line):
    argv = [str(a).format(**huge_field_files) for a in command]
    code, _, err = run_cli([*argv, "--out", tmp_path / "out"])
    assert code == EXIT_INPUT
    assert_one_clean_line(err, str(huge_field_files[data]), f"line {line}:", f"{LIMIT:,}")
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


# --------------------------------------------------------------------------- reference angles


def _table(tmp_path: Path, angles, name: str = "table.csv") -> Path:
    path = tmp_path / name
    rows = "".join(f"{i},{a!r}\n" for i, a in enumerate(angles))
    path.write_text("time_s,angle_deg\n" + rows, encoding="utf-8")
    return path


@pytest.mark.parametrize("angle", [-1e308, 1e300, 360.5, -361.0, 1e3])
def test_a_table_angle_beyond_one_turn_is_refused_with_row_line_and_range(tmp_path, angle):
    path = _table(tmp_path, [0.0, 5.0, angle, 0.0])
    with pytest.raises(ValueError) as info:
        TableReference(file=str(path))
    message = str(info.value)
    assert str(path) in message and "angle_deg" in message
    assert "data row 3 (line 4)" in message  # header = line 1
    assert f"-{MAX_REFERENCE_DEG:g} .. {MAX_REFERENCE_DEG:g} deg" in message
    assert f"{angle:.6g}" in message


def test_a_table_at_one_turn_is_read(tmp_path):
    path = _table(tmp_path, [0.0, MAX_REFERENCE_DEG, -MAX_REFERENCE_DEG])
    assert TableReference(file=str(path)).table()[1].tolist() == [0.0, 360.0, -360.0]


def test_a_table_line_counts_blank_lines_and_is_left_out_with_quotes(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("time_s,angle_deg\n0,0\n\n1,400\n", encoding="utf-8")
    with pytest.raises(ValueError, match=r"data row 2 \(line 4\)"):
        TableReference(file=str(path))
    path.write_bytes(b"time_s,angle_deg\r\n0,0\r\n\r\n1,0\r\n2,-400\r\n")
    with pytest.raises(ValueError, match=r"data row 3 \(line 5\)"):
        TableReference(file=str(path))
    path.write_text('time_s,angle_deg\n0,"0"\n1,400\n', encoding="utf-8")
    with pytest.raises(ValueError) as info:
        TableReference(file=str(path))
    assert "data row 2:" in str(info.value)  # no line: a quoted field may span lines


def _shipped_gait() -> str:
    return resources.files("pamsim").joinpath("data/normal_gait.mot").read_text()


def _gait_file(tmp_path: Path, value: str, row: int = 3) -> tuple[Path, int]:
    """The shipped gait with knee_angle_r of data row ``row`` (from 1) set to ``value``;
    returns the file and that row's line."""
    lines = _shipped_gait().splitlines()
    names_line = lines.index("endheader") + 1  # index of the column names
    knee = lines[names_line].split().index("knee_angle_r")
    index = names_line + row
    fields = lines[index].split()
    fields[knee] = value
    lines[index] = "\t".join(fields)
    path = tmp_path / "walk.mot"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path, index + 1


@pytest.mark.parametrize("value", ["1e300", "-1e308", "400", "-360.01"])
def test_a_gait_angle_beyond_one_turn_is_refused_with_its_line(tmp_path, value):
    path, line = _gait_file(tmp_path, value)
    with pytest.raises(ValueError) as info:
        GaitReference(file=str(path))
    message = str(info.value)
    assert str(path) in message and "'knee_angle_r'" in message
    assert f"line {line}:" in message and "-360 .. 360 deg" in message


def test_a_gait_file_names_the_line_of_a_value_that_is_not_a_number(tmp_path):
    path, line = _gait_file(tmp_path, "nan", row=7)
    with pytest.raises(ValueError, match=f"line {line}: 'nan' is not a finite number"):
        GaitReference(file=str(path))


def test_a_gait_file_within_the_bound_gives_its_angles(tmp_path):
    path, _ = _gait_file(tmp_path, "-359.5")
    samples = GaitReference(file=str(path)).samples_deg()
    shipped = GaitReference().samples_deg()
    assert samples[2] == 359.5  # flexion is -knee_angle_r
    np.testing.assert_array_equal(np.delete(samples, 2), np.delete(shipped, 2))


def test_check_refuses_a_huge_table_angle(tmp_path):
    _table(tmp_path, [0.0, -1e308, 0.0], "huge.csv")
    scenario = tmp_path / "s.toml"
    scenario.write_text('[reference]\nkind = "table"\nfile = "huge.csv"\n', encoding="utf-8")
    with pytest.raises(ConfigError):
        load_scenario(scenario)
    code, _, err = run_cli(["check", scenario])
    assert code == EXIT_INPUT and "Traceback" not in err
    assert "huge.csv" in err and "data row 2 (line 3)" in err and "-360 .. 360 deg" in err


# --------------------------------------------------------------------------- JSON


def test_json_text_writes_non_finite_numbers_as_null_and_says_where():
    document = {"rmse_deg": math.inf, "mae_deg": 1.5, "nrmse_pct": np.float64("nan"),
                "runs": [{"score": -math.inf}, {"score": np.float32(2.5)}],
                "pair": (1, np.int64(2)), "flag": np.bool_(True), "none": None}
    parsed = strict_json(json_text(document))
    assert parsed["rmse_deg"] is None and parsed["nrmse_pct"] is None
    assert parsed["mae_deg"] == 1.5 and parsed["runs"][1]["score"] == 2.5
    assert parsed["runs"][0]["score"] is None
    assert parsed["pair"] == [1, 2] and parsed["flag"] is True and parsed["none"] is None
    assert parsed["non_finite"] == {"rmse_deg": "Infinity", "nrmse_pct": "NaN",
                                    "runs[0].score": "-Infinity"}


def test_json_text_of_finite_numbers_is_json_dumps_exactly():
    document = {"a": 0.1, "b": [1, 2.5e-300, -0.0], "c": {"d": "x"}, "e": True}
    assert json_text(document) == json.dumps(document, indent=2) + "\n"
    assert "non_finite" not in strict_json(json_text(document))


def test_json_text_refuses_non_finite_numbers_when_told(tmp_path):
    with pytest.raises(ValueError) as info:
        json_text({"parameters": [{"low": 1.0, "high": math.inf}]}, nulls=False,
                  where="sweep.json")
    assert str(info.value).startswith("sweep.json: parameters[0].high is Infinity")


def test_json_text_cleans_what_default_returns():
    class Gain:
        value = math.nan

    parsed = strict_json(json_text({"kp": Gain()}, default=lambda g: g.value))
    assert parsed == {"kp": None, "non_finite": {"kp": "NaN"}}
    with pytest.raises(TypeError):
        json_text({"kp": Gain()})  # what JSON cannot hold, without a default, is refused


def test_run_writes_strict_json_when_a_metric_is_not_finite(tmp_path, monkeypatch):
    from pamsim.metrics import TrackingMetrics
    from pamsim.run.result import SimulationResult

    monkeypatch.setattr(SimulationResult, "metrics",
                        lambda self: TrackingMetrics(math.inf, math.inf, math.nan))
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT, encoding="utf-8")
    code, _, err = run_cli(["run", scenario, "--out", tmp_path / "out"])
    assert code == 0, err
    metrics = strict_json((tmp_path / "out" / "metrics.json").read_text(encoding="utf-8"))
    assert metrics["rmse_deg"] is None and metrics["nrmse_pct"] is None
    assert metrics["non_finite"] == {"rmse_deg": "Infinity", "mae_deg": "Infinity",
                                     "nrmse_pct": "NaN"}


# --------------------------------------------------------------------------- full disk


def _no_space(*args, **kwargs):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_a_full_disk_names_the_file_and_keeps_errno(tmp_path):
    target = tmp_path / "metrics.json"
    target.write_text("old", encoding="utf-8")

    def writer(tmp: Path) -> None:
        tmp.write_text("half")
        _no_space()

    with pytest.raises(OutputError) as info:
        atomic_write(target, writer)
    error = info.value
    assert isinstance(error, OSError) and error.errno == errno.ENOSPC
    assert error.filename == str(target)
    assert str(error).startswith(f"cannot write {target}: {os.strerror(errno.ENOSPC)}")
    assert "unchanged" in str(error)
    assert isinstance(error.__cause__, OSError)
    assert target.read_text(encoding="utf-8") == "old"
    assert list(tmp_path.iterdir()) == [target]


def test_a_folder_that_cannot_be_made_names_the_file(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputError) as info:
        atomic_write_text(blocker / "sub" / "a.json", "{}")
    assert info.value.filename == str(blocker / "sub" / "a.json")
    assert info.value.errno in (errno.ENOTDIR, errno.EEXIST)


def test_an_error_that_is_not_an_os_error_passes_unchanged(tmp_path):
    with pytest.raises(ZeroDivisionError):
        atomic_write(tmp_path / "a.txt", lambda tmp: 1 / 0)
    assert list(tmp_path.iterdir()) == []


@pytest.fixture
def full_disk(monkeypatch):
    """Every write to one of pamsim's temporary files runs out of space half way."""
    write_text, write_bytes, to_csv = Path.write_text, Path.write_bytes, pd.DataFrame.to_csv

    def runs_out(target) -> None:
        if str(target).endswith(".part"):
            write_bytes(Path(target), b"half")
            _no_space()

    def text(path, *args, **kwargs):
        runs_out(path)
        return write_text(path, *args, **kwargs)

    def data(path, *args, **kwargs):
        runs_out(path)
        return write_bytes(path, *args, **kwargs)

    def table(frame, path_or_buf=None, *args, **kwargs):
        runs_out(path_or_buf)
        return to_csv(frame, path_or_buf, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", text)
    monkeypatch.setattr(Path, "write_bytes", data)
    monkeypatch.setattr(pd.DataFrame, "to_csv", table)


def test_a_command_on_a_full_disk_prints_one_line_naming_the_file(tmp_path, full_disk):
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT, encoding="utf-8")
    out = tmp_path / "out"
    code, _, err = run_cli(["run", scenario, "--out", out])
    assert code != 0
    assert_one_clean_line(err, f"cannot write {out / 'timeseries.csv'}",
                          os.strerror(errno.ENOSPC), "the disk is full")
    assert not (out / "timeseries.csv").exists() and not partial_files(out)


# --------------------------------------------------------------------------- temporary files


def test_the_temporary_name_has_the_pattern_the_cleanup_removes(tmp_path):
    seen = []
    atomic_write(tmp_path / "fig.png", lambda tmp: (seen.append(tmp.name),
                                                    tmp.write_bytes(b"png")))
    match = PARTIAL_FILE.fullmatch(seen[0])
    assert match and match["name"] == "fig.png" and int(match["pid"]) == os.getpid()


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_remove_partial_files_removes_only_stale_files_of_the_pattern(tmp_path):
    dead = _dead_pid()
    stale = [tmp_path / ".metrics.json.k3_x9ab2.part",  # older pamsim (no pid)
             tmp_path / f".fig7_gait.png.{dead}-abcdefgh.part"]
    kept = [tmp_path / f".table2.csv.{os.getppid()}-abcdefgh.part",  # a live writer
            tmp_path / f".report.md.{os.getpid()}-a1b2c3d4.part",  # this process's own
            tmp_path / ".notes.part", tmp_path / ".a.short.part", tmp_path / "a.abcdefgh.part",
            tmp_path / ".a.ABCDEFGH.part", tmp_path / "metrics.json", tmp_path / ".hidden"]
    for path in stale + kept:
        path.write_text("x")
    (tmp_path / ".folder.abcdefgh.part").mkdir()
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / ".x.csv.abcdefgh.part").write_text("x")
    removed = remove_partial_files(tmp_path)
    assert sorted(removed) == sorted(stale)
    assert not any(path.exists() for path in stale)
    assert all(path.exists() for path in kept)
    assert (tmp_path / ".folder.abcdefgh.part").is_dir()
    assert (tmp_path / "sub" / ".x.csv.abcdefgh.part").exists()
    assert remove_partial_files(tmp_path) == []
    assert remove_partial_files(tmp_path / "missing") == []
    assert remove_partial_files(tmp_path / "metrics.json") == []


def test_a_command_removes_what_a_killed_run_left_in_its_out(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    leftovers = [out / ".figure.png.k3_x9ab2.part",
                 out / f".metrics.json.{_dead_pid()}-z9y8x7w6.part"]
    for path in leftovers:
        path.write_bytes(b"half a file")
    (out / "mine.txt").write_text("keep")
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT, encoding="utf-8")
    code, _, err = run_cli(["run", scenario, "--out", out])
    assert code == 0, err
    assert "removed 2 incomplete temporary file(s)" in err and str(out) in err
    assert not partial_files(out)
    assert sorted(p.name for p in out.iterdir()) == ["figure.png", "metrics.json", "mine.txt",
                                                     "timeseries.csv"]


def _interrupt_at_line(n: int):
    """A trace function raising KeyboardInterrupt at the ``n``-th line run in pamsim.io."""
    count = 0

    def local(frame, event, arg):
        nonlocal count
        if event == "line":
            count += 1
            if count == n:
                raise KeyboardInterrupt
        return local

    def calls(frame, event, arg):
        return local if frame.f_code.co_filename == pamsim_io.__file__ else None

    return calls


@pytest.mark.parametrize("existing", [False, True], ids=["new", "replaced"])
def test_an_interrupt_at_any_line_of_a_write_leaves_no_temporary_file(tmp_path, existing):
    target = tmp_path / "table2.csv"
    n, finished = 0, False
    while not finished:
        n += 1
        if existing:
            target.write_text("old", encoding="utf-8")
        sys.settrace(_interrupt_at_line(n))
        try:
            atomic_write_text(target, "new")
            finished = True
        except KeyboardInterrupt:
            pass
        finally:
            sys.settrace(None)
        assert not partial_files(tmp_path), f"interrupt at line {n} of the write"
        assert not target.exists() or target.read_text() in ("old", "new")
        assert n < 200
    assert n > 5 and target.read_text() == "new"


CHILD = """\
import os, signal, sys
# a process started in the background of a shell without job control ignores SIGINT;
# this one must not, whoever started the test
signal.signal(signal.SIGINT, signal.default_int_handler)
from pamsim.io import atomic_write_text
i = 0
try:
    print("ready", flush=True)
    while True:
        atomic_write_text(os.path.join(sys.argv[1], f"f{i % 7}.txt"), "x" * 100)
        i += 1
except KeyboardInterrupt:
    print(i, flush=True)
"""


@pytest.mark.slow
def test_a_real_sigint_during_writes_leaves_no_temporary_file(tmp_path):
    # A loop of writes interrupted by SIGINT at varying points; before atomic_write named
    # its file ahead of creating it, about one interrupt in 25 left a .part file.
    for trial in range(12):
        out = tmp_path / str(trial)
        out.mkdir()
        child = subprocess.Popen([sys.executable, "-c", CHILD, str(out)],
                                 stdout=subprocess.PIPE, text=True)
        assert child.stdout.readline() == "ready\n"
        with contextlib.suppress(subprocess.TimeoutExpired):
            child.wait(timeout=0.01 + 0.004 * trial)  # let it write for a while
        child.send_signal(signal.SIGINT)
        try:
            written, _ = child.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            child.kill()
            child.communicate()
            pytest.fail(f"trial {trial}: the writer did not stop on SIGINT")
        assert child.returncode == 0 and int(written) >= 0
        assert not partial_files(out), trial


def test_a_gait_file_in_radians_is_read_as_opensim_writes_it(tmp_path):
    """Under ``inDegrees=no`` OpenSim's rotational coordinates are in radians: the same
    gait written so gives the same reference, to rounding of the written digits."""
    lines = _shipped_gait().splitlines()
    names_line = lines.index("endheader") + 1
    columns = lines[names_line].split()
    knee = columns.index("knee_angle_r")
    out = []
    for i, line in enumerate(lines):
        if line.strip() == "inDegrees=yes":
            line = "inDegrees=no"
        elif i > names_line and line.split():
            fields = line.split()
            fields[knee] = repr(math.radians(float(fields[knee])))
            line = "\t".join(fields)
        out.append(line)
    path = tmp_path / "radians.mot"
    path.write_text("\n".join(out) + "\n", encoding="utf-8")
    np.testing.assert_allclose(GaitReference(file=str(path)).samples_deg(),
                               GaitReference().samples_deg(), rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(GaitReference(file=str(path)).samples_deg())) > 30.0  # in degrees
