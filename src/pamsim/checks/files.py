"""``pamsim check``: validate any file pamsim reads, and say what kind it is.

Four kinds of TOML file, told apart by their top-level keys:

- a **rig scenario** has a ``[rig]`` table (:mod:`pamsim.scenarios.rig`; run it with
  ``pamsim rig``);
- a **comparison file** has ``[controllers]``, ``[references]`` or ``[cases]``
  (:mod:`pamsim.studies.compare`; ``pamsim compare``);
- a **sweep** has ``kind`` (grid, random, monte-carlo), ``scenario``, ``samples``,
  ``[[parameters]]`` or ``[monte_carlo]`` (:mod:`pamsim.studies.sweep`; ``pamsim sweep``);
- a **plant scenario** has a ``[plant]`` table that names a ``kind``: a plant of your own
  (:mod:`pamsim.scenarios.plant`; ``pamsim run``);
- anything else is a **knee scenario** (:mod:`pamsim.scenarios`; ``pamsim run``).

A knee scenario is checked as ``pamsim run`` would check it before integrating
(:func:`pamsim.checks.preflight.preflight`), and a reference beyond the joint's reach is a
warning (:func:`pamsim.checks.diagnostics.reference_warnings`). A comparison file is checked
as ``pamsim compare`` checks it: every run (controller x reference x case) built and
checked as a scenario, with the reach warnings once each
(:func:`pamsim.studies.compare.compare_warnings`). The summary line names the command
that runs the file.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from pamsim.config_io import ConfigError, read_toml


class FileError(ConfigError):
    """A TOML file pamsim cannot read or parse, before its kind is known."""

    kind = "configuration file"

SWEEP_KEYS = ("kind", "scenario", "samples", "parameters", "monte_carlo", "seed")
COMPARE_KEYS = ("controllers", "references", "cases")
RUN_COMMANDS = {"knee": "pamsim run {path} --out DIR", "rig": "pamsim rig {path} --out DIR",
                "plant": "pamsim run {path} --out DIR",
                "sweep": "pamsim sweep {path} --out DIR",
                "compare": "pamsim compare {path} --out DIR"}
KIND_NAMES = {"knee": "a knee scenario", "rig": "a rig scenario", "plant": "a plant scenario",
              "sweep": "a sweep file",
              "compare": "a comparison file"}


def file_kind(path: str | Path) -> str:
    """``"knee"``, ``"rig"``, ``"plant"``, ``"compare"`` or ``"sweep"``: the kind of a TOML
    file pamsim reads.

    Raises
    ------
    ConfigError
        If the file cannot be read or is not valid TOML.
    """
    data = read_toml(path, FileError)
    if "rig" in data:
        return "rig"
    if any(key in data for key in COMPARE_KEYS):  # before the sweep: both may name a scenario
        return "compare"
    if any(key in data for key in SWEEP_KEYS):
        return "sweep"
    if isinstance(data.get("plant"), dict) and "kind" in data["plant"]:
        return "plant"
    return "knee"


@dataclass(frozen=True)
class CheckReport:
    """What ``pamsim check`` found in a valid file: a summary line and warnings."""

    kind: str
    summary: str
    warnings: list[str] = field(default_factory=list)


def check_file(path: str | Path) -> CheckReport:
    """Validate a scenario, rig scenario, sweep or comparison file as the command that runs
    it would.

    Raises
    ------
    ConfigError
        Naming every invalid field (or the line) of the file.
    """
    kind = file_kind(path)
    if kind == "rig":
        from pamsim.scenarios.rig import load_rig_scenario

        rig = load_rig_scenario(path)
        return CheckReport(kind, f"{path}: valid rig scenario {rig.name!r} (run it with "
                                 f"`{RUN_COMMANDS[kind].format(path=path)}`)")
    if kind == "sweep":
        from pamsim.studies.sweep import load_sweep

        sweep = load_sweep(path)
        return CheckReport(kind, f"{path}: valid {sweep.kind} sweep {sweep.name!r}, "
                                 f"{sweep.n_runs} runs over {len(sweep.parameters)} parameter(s) "
                                 f"(run it with `{RUN_COMMANDS[kind].format(path=path)}`)")
    if kind == "compare":
        from pamsim.studies.compare import compare_warnings, counts_text, load_compare_spec

        spec, runs = load_compare_spec(path)
        return CheckReport(kind, f"{path}: valid comparison {spec.name!r}, {len(runs)} runs "
                                 f"({counts_text(runs)}), each checked as pamsim run checks a "
                                 f"scenario (run it with "
                                 f"`{RUN_COMMANDS[kind].format(path=path)}`)",
                           compare_warnings(runs))
    if kind == "plant":
        from pamsim.checks.preflight import preflight_plant
        from pamsim.scenarios.plant import load_plant_scenario

        scenario = load_plant_scenario(path)
        preflight_plant(scenario, str(path))
        shapes = ", ".join(f"{name}: {shape.kind}" for name, shape in scenario.reference.items())
        return CheckReport(kind, f"{path}: valid plant scenario {scenario.name!r} (plant "
                                 f"{scenario.spec.kind!r}; references {shapes}; run it with "
                                 f"`{RUN_COMMANDS[kind].format(path=path)}`)")
    from pamsim.checks.diagnostics import reference_warnings
    from pamsim.checks.preflight import preflight
    from pamsim.scenarios import load_scenario

    scenario = load_scenario(path)
    preflight(scenario, str(path))
    return CheckReport(kind, f"{path}: valid scenario {scenario.name!r} "
                             f"({scenario.reference.kind} reference; run it with "
                             f"`{RUN_COMMANDS[kind].format(path=path)}`)",
                       reference_warnings(scenario))


def refuse_other_kind(path: str | Path, expected: str) -> None:
    """Raise a ValueError pointing to the right command if ``path`` is not ``expected``."""
    kind = file_kind(path)
    if kind != expected:
        raise ValueError(f"{path}: {KIND_NAMES[kind]}, not {KIND_NAMES[expected]}; run it with "
                         f"`{RUN_COMMANDS[kind].format(path=path)}`")
