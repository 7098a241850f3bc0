"""``pamsim compare``'s file: labels that name files, paths from the file, one reader."""
from __future__ import annotations

import math
from pathlib import Path

import pytest

from pamsim.io import inside, name_problem
from pamsim.scenarios import ConfigError
from pamsim.studies.compare import Run, load_compare, write_compare

BASE = """
[controllers]
pid = { kind = "pid" }

[references]
sine = { kind = "sine" }
"""


def _write(tmp_path: Path, text: str, name: str = "c.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("label", ["../../../x", "/tmp/x", "a/b", "..", ".hidden", "a b",
                                   "", "x" * 65, "a\\b", "nul\x00"])
@pytest.mark.parametrize("table", ["controllers", "references", "cases"])
def test_a_label_that_is_no_safe_file_name_is_refused_naming_file_and_table(
        tmp_path, table, label):
    tables = {"controllers": '{ kind = "pid" }', "references": '{ kind = "sine" }',
              "cases": "{}"}
    text = ""
    for name, value in tables.items():
        text += f"[{name}]\nok = {value}\n"
        if name == table:
            text += f'"{_toml(label)}" = {value}\n'
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as error:
        load_compare(path)
    message = str(error.value)
    assert str(path) in message and f"{table}: the label" in message
    assert "cannot name a file" in message
    assert not any(tmp_path.parent.glob("x-*.toml"))


def _toml(text: str) -> str:
    return text.replace("\\", "\\\\").replace("\x00", "\\u0000")


def test_safe_names_pass():
    for label in ("pid", "sliding-mode", "case_1", "gait.1.2s", "kp+ki", "A9"):
        assert name_problem(label) is None, label


def test_two_pairs_that_name_the_same_winners_file_are_refused(tmp_path):
    path = _write(tmp_path, """
[controllers]
pid = { kind = "pid" }
[references]
c = { kind = "sine" }
b-c = { kind = "sine" }
[cases.a-b]
[cases.a]
""")
    with pytest.raises(ConfigError, match="same winners file 'a-b-c.toml'"):
        load_compare(path)


def test_a_nested_comparison_file_is_refused_without_a_traceback(tmp_path):
    path = _write(tmp_path, "x = " + "[" * 5000 + "]" * 5000 + "\n" + BASE)
    with pytest.raises(ConfigError, match="nested"):
        load_compare(path)


def test_a_reference_table_resolves_from_the_comparison_file(tmp_path, monkeypatch):
    folder = tmp_path / "study"
    folder.mkdir()
    (folder / "steps.csv").write_text("time_s,angle_deg\n0,0\n1,10\n2,0\n", encoding="utf-8")
    path = _write(folder, BASE.replace('sine = { kind = "sine" }',
                                       'steps = { kind = "table", file = "steps.csv" }'))
    monkeypatch.chdir(tmp_path)  # not the file's folder
    (run,) = load_compare(path)
    assert Path(run.scenario.reference.file) == folder / "steps.csv"


def test_the_writer_refuses_a_path_outside_out(tmp_path):
    """Labels are checked at load; the writer checks again what it is handed."""
    run = load_compare(_write(tmp_path, BASE))[0]
    bad = Run(run.controller, "sine", "../../escape", run.scenario)
    row = {"controller": "pid", "reference": "sine", "disturbance": "../../escape",
           "rmse_deg": 1.0, "mae_deg": 2.0, "nrmse_pct": 3.0, "overshoot_deg": math.nan,
           "settling_s": math.nan, "valve_saturation_pct": 0.0, "air_use_NL": 0.1,
           "command_rms_rate": 0.0, "failed": ""}
    out = tmp_path / "deep" / "out"
    with pytest.raises(ValueError, match="not inside"):
        write_compare(out, [bad], [row], "t")
    assert not list(tmp_path.rglob("escape*"))


def test_inside_accepts_a_plain_name_and_refuses_escapes(tmp_path):
    assert inside(tmp_path, "winners", "a-b.toml") == tmp_path.resolve() / "winners" / "a-b.toml"
    for parts in (("..", "x"), ("/etc", "x"), ("winners", "..", "..", "x"), (".",)):
        with pytest.raises(ValueError):
            inside(tmp_path, *parts)
    (tmp_path / "link").symlink_to(tmp_path.parent)
    with pytest.raises(ValueError):
        inside(tmp_path, "link", "x")
