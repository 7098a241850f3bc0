"""Hostile configuration files: a committed corpus of reproducers and a property-based fuzz.

Every file pamsim reads (knee scenario, rig scenario, sweep) goes through the command
line's loader; whatever the bytes, the result is exit status 0 (valid) or 2 (invalid)
with one message that names the file and a field or line, never a traceback. The
corpus (``tests/corpus``, described by its ``manifest.toml``) holds the reproducers of
the crashes found by fuzzing; the property test mutates the shipped examples at random
(derandomised, so every run tries the same files). ``scripts/fuzz_configs.py`` runs the
same idea over 10,000 files.
"""
from __future__ import annotations

import contextlib
import io
import re
import shutil
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pamsim.cli import EXIT_INPUT, main
from pamsim.scenarios import dump_scenario, load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[1]
CORPUS = Path(__file__).resolve().parent / "corpus"
MANIFEST = tomllib.loads((CORPUS / "manifest.toml").read_text(encoding="utf-8"))["case"]
EXAMPLES = ROOT / "examples"


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    """``main(argv)`` in this process: (exit status, stdout, stderr); an escaping
    exception fails the test with its traceback."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    # the compile notice of a kernel this process compiles first is no part of the answer
    answer = "".join(line for line in err.getvalue().splitlines(keepends=True)
                     if not line.startswith("pamsim: compiling"))
    return code, out.getvalue(), answer


def command_line(command: str, path: Path, out: Path) -> list[str]:
    name, *flags = command.split()
    if name == "check":
        return ["check", str(path)]
    return [name, str(path), "--out", str(out), *flags]


# --------------------------------------------------------------------------- the corpus


def test_every_corpus_file_is_in_the_manifest():
    listed = {case["file"] for case in MANIFEST}
    on_disk = {p.name for p in CORPUS.glob("*.toml") if p.name != "manifest.toml"}
    assert on_disk == listed


@pytest.mark.parametrize("case", MANIFEST, ids=[c["file"] for c in MANIFEST])
def test_corpus_file(case, tmp_path, monkeypatch):
    monkeypatch.chdir(CORPUS)  # relative paths, as a user in that folder would type them
    path = Path(case["file"])
    for command in case["commands"]:
        out = tmp_path / command.replace(" ", "_").replace("-", "")
        code, _, err = run_cli(command_line(command, path, out))
        assert code == case.get("exit", EXIT_INPUT), (command, err)
        if code == 0:
            continue
        assert err.startswith("pamsim: invalid"), (command, err)
        assert "Traceback" not in err
        assert str(path) in err, (command, err)
        for needle in case.get("contains", []):
            assert needle in err, (command, needle, err)
        for needle in case.get("absent", []):
            assert needle not in err, (command, needle, err)
        assert len(err) <= case.get("max_message_chars", 3000), (command, len(err))
        assert not out.exists(), f"{command} wrote {out} although the file is invalid"
    if case.get("dump_round_trip"):
        scenario = load_scenario(path)
        text = dump_scenario(scenario)
        tomllib.loads(text)  # valid TOML, control characters escaped
        assert parse_scenario(text) == scenario


# --------------------------------------------------------------------------- the fuzz

KEY_LINE = re.compile(r"^(\s*)([A-Za-z0-9_]+)(\s*=\s*)(.*)$")
SPECIAL = ["[" * 200 + "]" * 200, "{a = " * 100 + "1" + "}" * 100, "1" + "0" * 4400,
           "0x" + "f" * 4400, '"' + "x" * 5000 + '"', "[]", "{}", "[1, 2]", '"\\u0000"',
           '"\\u007f"', "1979-05-27T07:32:00Z", '"/dev/zero"', '"/"', '"nonexistent.csv"',
           '"table"', '"gait"', '"iso6358"', '"monte-carlo"', "1e-321", "5e-324", "-0.0",
           "1000000000000", "\x7f", '"unterminated', "= =", "[[x]]"]
FIELD_WORDS = None


def field_words() -> set[str]:
    """Every field name of the three schemas, and their sections."""
    global FIELD_WORDS
    if FIELD_WORDS is None:
        import typing

        from pydantic import BaseModel

        from pamsim.scenarios import Scenario
        from pamsim.scenarios.rig import RigScenario
        from pamsim.studies.sweep import SweepSpec

        words: set[str] = set()

        def walk(model):
            for name, info in model.model_fields.items():
                words.add(name)
                stack = [info.annotation]
                while stack:
                    a = stack.pop()
                    if isinstance(a, type) and issubclass(a, BaseModel):
                        walk(a)
                    stack.extend(typing.get_args(a))

        for model in (Scenario, RigScenario, SweepSpec):
            walk(model)
        FIELD_WORDS = words
    return FIELD_WORDS


def float_literal(x: float) -> str:
    return repr(x)  # inf, nan, 5e-324 ... are TOML floats as Python writes them


def string_literal(text: str) -> str:
    from pamsim.scenarios import toml_string

    try:
        return toml_string(text)
    except ValueError:  # a lone surrogate: written raw, which no TOML file may hold
        return '"' + text.encode("utf-8", "surrogatepass").decode("utf-8", "replace") + '"'


VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(float_literal),
    st.integers(min_value=-10**20, max_value=10**20).map(str),
    st.text(max_size=30).map(string_literal),
    st.booleans().map(lambda b: "true" if b else "false"),
    st.sampled_from(SPECIAL),
)


@pytest.fixture(scope="module")
def seeds(tmp_path_factory):
    """(folder, text) of every shipped example, copied so that relative paths resolve."""
    work = tmp_path_factory.mktemp("fuzz")
    shutil.copytree(EXAMPLES, work / "examples")
    return [(p.parent, p.read_text(encoding="utf-8"))
            for p in sorted((work / "examples").rglob("*.toml"))]


@settings(max_examples=300, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(data=st.data())
def test_mutated_files_are_accepted_or_rejected_with_a_named_field(seeds, data):
    folder, text = data.draw(st.sampled_from(seeds), label="seed")
    lines = text.split("\n")
    keys = [i for i, line in enumerate(lines)
            if KEY_LINE.match(line) and not line.lstrip().startswith("#")]
    touched = set()
    for _ in range(data.draw(st.integers(1, 3), label="mutations")):
        op = data.draw(st.sampled_from(["replace", "replace", "delete", "add", "bytes"]),
                       label="op")
        if op in ("replace", "delete") and keys:
            i = data.draw(st.sampled_from(keys), label="line")
            match = KEY_LINE.match(lines[i])
            if match is None:
                continue
            touched.add(match.group(2))
            lines[i] = ("" if op == "delete" else
                        f"{match.group(1)}{match.group(2)}{match.group(3)}"
                        f"{data.draw(VALUES, label='value')}")
        elif op == "add":
            name = data.draw(st.sampled_from(sorted(field_words()) + ["zz_unknown"]),
                             label="key")
            at = data.draw(st.integers(0, len(lines)), label="at")
            lines.insert(at, f"{name} = {data.draw(VALUES, label='value')}")
            touched.add(name)
    raw = "\n".join(lines).encode("utf-8", "surrogatepass")
    if data.draw(st.booleans(), label="bad byte"):
        at = data.draw(st.integers(0, len(raw)), label="byte at")
        raw = raw[:at] + data.draw(st.sampled_from([b"\xe9", b"\x00", b"\xff\xfe", b""]),
                                   label="byte") + raw[at:]
    path = folder / "mutant.toml"
    path.write_bytes(raw)
    code, _, err = run_cli(["check", str(path)])
    assert code in (0, EXIT_INPUT), err
    if code == EXIT_INPUT:
        assert err.startswith("pamsim: invalid") and "Traceback" not in err, err
        assert str(path) in err, err
        named = (re.search(r"\bline \d+", err) or any(t in err for t in touched)
                 or set(re.findall(r"[A-Za-z_][A-Za-z0-9_]*", err)) & field_words())
        assert named, err
        assert len(err) < 20_000, len(err)
