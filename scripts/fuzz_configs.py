"""Fuzz pamsim's configuration loaders with mutated scenario, rig and sweep files.

Takes the shipped example files (knee scenarios, rig scenarios, sweeps) and the files
``pamsim defaults`` writes, mutates each copy at random (a value replaced by an extreme,
wrong-typed, huge or deeply nested literal; a key deleted, added or misspelt; a section
renamed; bytes that are not UTF-8, a NUL, a truncation, a doubled line...) and runs it
through the command line's loader, ``pamsim check FILE``, in this process. Reports

- tracebacks: an exception escaping :func:`pamsim.cli.main` (expected: 0);
- exit statuses other than 0 (valid) and 2 (invalid input) (expected: 0);
- rejections whose message does not name the file, or names no field (a dotted key
  of the file's schema, the mutated key, or a line of the file) (expected: 0);
- files that took longer than ``--slow`` seconds, and the largest message.

Usage::

    python scripts/fuzz_configs.py                 # 10,000 files, seed 0
    python scripts/fuzz_configs.py -n 2000 --seed 3 --json
    python scripts/fuzz_configs.py --keep fuzz-failures/   # keep the files that failed

The mutations are a pure function of ``--seed``: the same seed gives the same files.
"""
from __future__ import annotations

import argparse
import collections
import contextlib
import io
import json
import math
import random
import re
import shutil
import signal
import sys
import tempfile
import time
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

# --------------------------------------------------------------------------- the values

NUMBERS = ["0", "-0.0", "1e-321", "5e-324", "1e-200", "-1e-200", "1e300", "-1e300", "inf",
           "-inf", "nan", "-1", "1e9", "1000000000000", "9223372036854775808",
           "0x7fffffffffffffff", "2.5", "0.5", "100", "1_000", "+1.0", "0.0001"]
OTHERS = ["true", "false", '"4"', "[]", "{}", "[1, 2]", "[1.0, \"a\"]", '""', '"\\u0000"',
          '"\\u007f"', '"\\u202e"', '"\\ud800"', "1979-05-27T07:32:00Z", "07:32:00",
          '"../../../etc/passwd"', '"/dev/zero"', '"/"', '"/etc/passwd"', '"nonexistent.csv"',
          '"endheader_only.mot"', '"binary.csv"', '"latin1.csv"', '"step_table.csv"',
          '"gait"', '"table"', '"square"', '"sine"', '"triangle"', '"iso6358"', '"orifice"',
          '"rk4"', '"euler"', '"random"', '"grid"', '"monte-carlo"', '"log"', '"normal"',
          '"hold"', '"linear"', '"knee_angle_r"', '"time"', "'literal'", '"""multi\nline"""']


def huge_literals(rng: random.Random) -> list[str]:
    """Literals that are large: long strings, long integers, deep nesting."""
    depth = rng.choice([40, 200, 600, 2000])
    return [
        "1" + "0" * rng.choice([4000, 4400, 20000]),
        '"' + "x" * rng.choice([300, 10**5, 10**6]) + '"',
        "[" * depth + "]" * depth,
        "{a = " * depth + "1" + "}" * depth,
        "[" + ", ".join(["1.0"] * rng.choice([1000, 10**5])) + "]",
        '"' + "\\u0000" * 1000 + '"',
    ]


def field_bounds() -> dict[str, list[tuple]]:
    """Every field name of the scenario, rig and sweep schemas -> its (low, high) bounds."""
    import typing

    from pydantic import BaseModel

    from pamsim.scenarios import Scenario
    from pamsim.scenarios.rig import RigScenario
    from pamsim.studies.sweep import SweepSpec

    out: dict[str, list[tuple]] = collections.defaultdict(list)
    seen = set()

    def models(annotation):
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            return [annotation]
        return [m for a in typing.get_args(annotation) for m in models(a)]

    def walk(model):
        if model in seen:
            return
        seen.add(model)
        for name, info in model.model_fields.items():
            low = high = None
            for item in info.metadata:
                for attr in ("gt", "ge"):
                    if getattr(item, attr, None) is not None:
                        low = getattr(item, attr)
                for attr in ("lt", "le"):
                    if getattr(item, attr, None) is not None:
                        high = getattr(item, attr)
            out[name].append((low, high))
            for sub in models(info.annotation):
                walk(sub)

    for model in (Scenario, RigScenario, SweepSpec):
        walk(model)
    return dict(out)


def near_bounds(rng: random.Random, bounds: list[tuple]) -> str:
    """A value at, just outside or inside one of a field's bounds."""
    low, high = rng.choice(bounds)
    candidates = []
    for bound in (low, high):
        if isinstance(bound, (int, float)) and math.isfinite(bound):
            b = float(bound)
            candidates += [repr(b), repr(math.nextafter(b, math.inf)),
                           repr(math.nextafter(b, -math.inf)), repr(b * (1 + 1e-12)),
                           repr(b + rng.uniform(-1, 1) * max(abs(b), 1.0) * 0.1)]
    if isinstance(low, (int, float)) and isinstance(high, (int, float)):
        candidates.append(repr(rng.uniform(float(low), float(high))))
        if float(low) > 0:
            candidates.append(repr(math.exp(rng.uniform(math.log(float(low)),
                                                         math.log(float(high))))))
    return rng.choice(candidates) if candidates else rng.choice(NUMBERS)


# --------------------------------------------------------------------------- mutations

KEY_LINE = re.compile(r"^(\s*)([A-Za-z0-9_\-\.\"]+)(\s*=\s*)(.*)$")
HEADER = re.compile(r"^\s*\[\[?\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")


class Mutant:
    """A mutated file: its bytes and what the mutation touched (for the message check)."""

    def __init__(self, data: bytes, touched: set[str], note: str):
        self.data, self.touched, self.note = data, touched, note


def key_lines(lines: list[str]) -> list[tuple[int, str, str]]:
    """(index, section, key) of every ``key = value`` line."""
    out, section = [], ""
    for i, line in enumerate(lines):
        header = HEADER.match(line)
        if header:
            section = header.group(1)
            continue
        match = KEY_LINE.match(line)
        if match and not line.lstrip().startswith("#"):
            out.append((i, section, match.group(2)))
    return out


def value_literal(rng: random.Random, key: str, bounds: dict) -> str:
    roll = rng.random()
    if key in bounds and roll < 0.35:
        return near_bounds(rng, bounds[key])
    if roll < 0.6:
        return rng.choice(NUMBERS)
    if roll < 0.88:
        return rng.choice(OTHERS)
    return rng.choice(huge_literals(rng))


def mutate_text(rng: random.Random, text: str, bounds: dict) -> tuple[str, set[str], str]:
    """One text-level mutation of a TOML file."""
    lines = text.split("\n")
    keys = key_lines(lines)
    headers = [i for i, line in enumerate(lines) if HEADER.match(line)]
    op = rng.choice(["replace"] * 6 + ["delete", "add_unknown", "add_known", "rename_section",
                                       "duplicate", "table_to_value"])
    if op == "replace" and keys:
        i, section, key = rng.choice(keys)
        match = KEY_LINE.match(lines[i])
        literal = value_literal(rng, key, bounds)
        lines[i] = f"{match.group(1)}{key}{match.group(3)}{literal}"
        return "\n".join(lines), {key}, f"{section}.{key} = {literal[:40]}"
    if op == "delete" and keys:
        i, section, key = rng.choice(keys)
        del lines[i]
        return "\n".join(lines), {key}, f"delete {section}.{key}"
    if op == "add_unknown":
        name = rng.choice(["zz_unknown", "radius", "kp", "durations_s", "Name", "kind2"])
        at = rng.choice(headers) + 1 if headers and rng.random() < 0.7 else 0
        lines.insert(at, f"{name} = 1.0")
        return "\n".join(lines), {name}, f"add {name}"
    if op == "add_known":
        name = rng.choice(sorted(bounds))
        at = rng.choice(headers) + 1 if headers and rng.random() < 0.8 else 0
        literal = value_literal(rng, name, bounds)
        lines.insert(at, f"{name} = {literal}")
        return "\n".join(lines), {name}, f"add {name} = {literal[:40]}"
    if op == "rename_section" and headers:
        i = rng.choice(headers)
        name = HEADER.match(lines[i]).group(1)
        new = rng.choice([name + "s", name.replace(".", ".x"), "plant", "rig", "scenario",
                          "reference", "simulation.extra", "plant.muscle.inner"])
        lines[i] = lines[i].replace(name, new, 1)
        return "\n".join(lines), {name.split(".")[-1], new.split(".")[-1]}, f"[{name}] -> [{new}]"
    if op == "duplicate" and keys:
        i, section, key = rng.choice(keys)
        lines.insert(i, lines[i])
        return "\n".join(lines), {key}, f"duplicate {section}.{key}"
    if op == "table_to_value" and headers:
        i = rng.choice(headers)
        name = HEADER.match(lines[i]).group(1)
        parent, _, leaf = name.rpartition(".")
        lines[i] = (f"[{parent}]\n{leaf} = {rng.choice(NUMBERS)}" if parent
                    else f"{leaf} = {rng.choice(NUMBERS)}")
        return "\n".join(lines), {leaf}, f"[{name}] -> value"
    return text, set(), "none"


def mutate_bytes(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    """One byte-level mutation."""
    op = rng.choice(["latin1", "nul", "bom", "truncate", "crlf", "random_byte", "delete_byte"])
    at = rng.randrange(len(data) + 1)
    if op == "latin1":
        return data[:at] + b"\xe9" + data[at:], "byte 0xe9"
    if op == "nul":
        return data[:at] + b"\x00" + data[at:], "NUL byte"
    if op == "bom":
        return b"\xef\xbb\xbf" + data, "BOM"
    if op == "truncate":
        return data[:at], f"truncated at {at}"
    if op == "crlf":
        return data.replace(b"\n", b"\r\n"), "CRLF"
    if op == "random_byte":
        return data[:at] + bytes([rng.randrange(256)]) + data[at:], "random byte"
    return data[:at] + data[at + 1:], "deleted byte"


def make_mutant(rng: random.Random, seed_text: str, bounds: dict) -> Mutant:
    text, touched, notes = seed_text, set(), []
    for _ in range(rng.choice([1, 1, 1, 2, 3])):
        text, t, note = mutate_text(rng, text, bounds)
        touched |= t
        notes.append(note)
    data = text.encode("utf-8", errors="surrogatepass")
    if rng.random() < 0.12:
        data, note = mutate_bytes(rng, data)
        notes.append(note)
        touched.add("line")
    return Mutant(data, touched, "; ".join(notes))


# --------------------------------------------------------------------------- the seeds


def seed_files(work: Path) -> list[tuple[Path, str]]:
    """(folder to write the mutant in, seed text) for every seed."""
    from pamsim.scenarios import dump_scenario
    from pamsim.scenarios.rig import dump_rig_scenario, paper_rig_scenarios
    from pamsim.studies.paper import paper_scenarios

    shutil.copytree(EXAMPLES, work / "examples")
    folder = work / "examples"
    (folder / "endheader_only.mot").write_text("normal_gait\nversion=1\nendheader\n")
    (folder / "binary.csv").write_bytes(bytes(range(256)) * 4)
    (folder / "latin1.csv").write_bytes("time_s,angle_deg\n0,1\n# caf\xe9\n".encode("latin-1"))
    seeds = []
    for path in sorted(folder.rglob("*.toml")):
        seeds.append((path.parent, path.read_text(encoding="utf-8")))
    for scenario in paper_scenarios().values():
        seeds.append((folder, dump_scenario(scenario)))
    for scenario in paper_rig_scenarios().values():
        seeds.append((folder / "rig", dump_rig_scenario(scenario)))
    return seeds


# --------------------------------------------------------------------------- running


class Timeout(Exception):
    """A file (or a run) that took longer than ``--timeout``."""


def _alarm(signum, frame):
    raise Timeout()


def all_field_names(bounds: dict) -> set[str]:
    return set(bounds) | {"scenario", "parameters", "monte_carlo", "plant", "rig", "reference",
                          "controller", "simulation", "start", "muscle", "joint", "pneumatics",
                          "valve", "kind", "name", "values", "samples"}


def names_a_field(message: str, mutant: Mutant, fields: set[str]) -> bool:
    if re.search(r"\bline \d+", message):
        return True
    if any(t and t in message for t in mutant.touched):
        return True
    words = set(re.findall(r"[A-Za-z_][A-Za-z0-9_]*", message))
    return bool(words & fields)


def run_one(path: Path, timeout: float, argv: list[str] | None = None
            ) -> tuple[int | None, str, str | None, float, str]:
    """(exit status or None, stderr, traceback or None, seconds, stdout) of ``pamsim check
    path`` (or of ``argv``)."""
    from pamsim.cli import main

    err, out = io.StringIO(), io.StringIO()
    started = time.perf_counter()
    tb = None
    code = None
    signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, timeout)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            code = main(argv or ["check", str(path)])
    except Timeout:
        code = "timeout"
    except SystemExit as exit_:
        code = exit_.code if isinstance(exit_.code, int) else 1
    except BaseException as error:  # noqa: BLE001 - that is what we count
        if isinstance(error, KeyboardInterrupt):
            raise
        tb = "".join(traceback.format_exception(error))
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
    return code, err.getvalue(), tb, time.perf_counter() - started, out.getvalue()


def run_command(path: Path, summary: str, out: Path) -> list[str] | None:
    """The command that runs a file ``pamsim check`` accepted (None for a long knee run)."""
    if ": valid rig scenario" in summary:
        return ["rig", str(path), "--out", str(out)]
    if re.search(r": valid (grid|random|monte-carlo) sweep", summary):
        return ["sweep", str(path), "--out", str(out), "--dry-run"]
    from pamsim.scenarios import load_scenario

    scenario = load_scenario(path)
    if scenario.simulation.duration_s * scenario.controller.sample_rate_hz > 20_000:
        return None
    return ["run", str(path), "--out", str(out)]


def location(tb: str) -> str:
    """``Type at file:line`` of the innermost pamsim frame of a traceback."""
    frames = re.findall(r'File "([^"]+)", line (\d+)', tb)
    last = tb.strip().splitlines()[-1] if tb.strip() else "?"
    kind = last.split(":")[0]
    inner = [f for f in frames if "pamsim" in f[0]] or frames
    where = f"{Path(inner[-1][0]).name}:{inner[-1][1]}" if inner else "?"
    return f"{kind} at {where}"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("-n", "--files", type=int, default=10_000, help="mutated files (10000)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=20.0, help="seconds per file (20)")
    parser.add_argument("--slow", type=float, default=2.0, help="report files slower than this")
    parser.add_argument("--keep", type=Path, help="copy failing files into this folder")
    parser.add_argument("--json", action="store_true", help="print the counts as JSON")
    parser.add_argument("--runs", type=int, default=100,
                        help="also run this many accepted files with the command that runs them "
                             "(pamsim run / rig / sweep --dry-run; knee runs of at most 20,000 "
                             "control samples): check must accept only what runs (100)")
    args = parser.parse_args(argv)

    rng = random.Random(args.seed)
    bounds = field_bounds()
    fields = all_field_names(bounds)
    counts = collections.Counter()
    tracebacks: dict[str, list] = collections.defaultdict(list)
    unnamed, other_exit, slow, run_refused = [], [], [], []
    runs = collections.Counter()
    largest = (0, "")
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="pamsim-fuzz-") as tmp:
        work = Path(tmp)
        seeds = seed_files(work)
        for i in range(args.files):
            folder, text = seeds[rng.randrange(len(seeds))]
            mutant = make_mutant(rng, text, bounds)
            path = folder / f"mutant_{i:05d}.toml"
            path.write_bytes(mutant.data)
            code, err, tb, seconds, stdout = run_one(path, args.timeout)
            failed = False
            if tb is not None:
                counts["traceback"] += 1
                tracebacks[location(tb)].append((i, mutant.note, tb))
                failed = True
            elif code == "timeout":
                other_exit.append((i, code, mutant.note, ""))
                failed = True
            elif code == 0:
                counts["valid"] += 1
                argv = (run_command(path, stdout, work / "out")
                        if runs["done"] < args.runs else None)
                if argv is not None:
                    runs["done"] += 1
                    code, err, tb, _, _ = run_one(path, args.timeout, argv)
                    if code == "timeout":
                        runs["timeout"] += 1
                        slow.append((i, f"> {args.timeout:g} (run)", mutant.note))
                    elif tb is not None:
                        counts["traceback"] += 1
                        tracebacks[location(tb) + f" ({argv[0]})"].append((i, mutant.note, tb))
                        failed = True
                    elif code == 3:
                        runs["numerical"] += 1
                    elif code != 0:
                        run_refused.append((i, code, mutant.note, err[:300]))
                        failed = True
            elif code == 2:
                counts["rejected"] += 1
                if str(path) not in err or not names_a_field(err, mutant, fields):
                    unnamed.append((i, mutant.note, err[:300]))
                    failed = True
                if len(err) > largest[0]:
                    largest = (len(err), mutant.note)
            else:
                other_exit.append((i, code, mutant.note, err[:300]))
                failed = True
            if seconds > args.slow:
                slow.append((i, round(seconds, 2), mutant.note))
            if failed and args.keep is not None:
                args.keep.mkdir(parents=True, exist_ok=True)
                shutil.copy(path, args.keep / path.name)
            path.unlink()
    report = {
        "files": args.files, "seed": args.seed, "seconds": round(time.perf_counter() - started, 1),
        "valid": counts["valid"], "rejected": counts["rejected"],
        "tracebacks": counts["traceback"], "other_exit_status": len(other_exit),
        "rejections_not_naming_file_and_field": len(unnamed), "slow_files": len(slow),
        "runs_of_accepted_files": runs["done"], "runs_failed_numerically": runs["numerical"],
        "runs_refused_after_check_accepted": len(run_refused),
        "runs_longer_than_timeout": runs["timeout"],
        "largest_message_chars": largest[0],
        "traceback_kinds": {k: len(v) for k, v in sorted(tracebacks.items(),
                                                          key=lambda kv: -len(kv[1]))},
    }
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"{args.files} mutated files (seed {args.seed}) in {report['seconds']} s: "
              f"{report['valid']} valid, {report['rejected']} rejected (exit 2), "
              f"{report['tracebacks']} tracebacks, {len(other_exit)} other exit statuses, "
              f"{len(unnamed)} rejections not naming the file and a field, "
              f"{len(slow)} slower than {args.slow:g} s; largest message {largest[0]} characters")
        print(f"ran {runs['done']} accepted files: {runs['numerical']} failed numerically "
              f"(exit 3), {len(run_refused)} refused although check accepted them, "
              f"{runs['timeout']} longer than {args.timeout:g} s")
        for i, code, note, err in run_refused[:10]:
            print(f"\nrefused by the run (exit {code}), file {i}: {note}\n  {err.strip()[:300]}")
        for kind, cases in sorted(tracebacks.items(), key=lambda kv: -len(kv[1])):
            i, note, tb = cases[0]
            print(f"\n{len(cases)} x {kind}; e.g. file {i}: {note}\n"
                  + "\n".join(tb.strip().splitlines()[-3:]))
        for i, note, err in unnamed[:10]:
            print(f"\nnot named, file {i}: {note}\n  {err.strip()[:300]}")
        for i, code, note, err in other_exit[:10]:
            print(f"\nexit {code}, file {i}: {note}\n  {err.strip()[:300]}")
        for i, seconds, note in slow[:10]:
            print(f"slow: file {i} took {seconds} s: {note}")
    bad = report["tracebacks"] + len(other_exit) + len(unnamed) + len(run_refused)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
