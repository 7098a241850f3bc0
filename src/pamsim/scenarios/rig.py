"""Rig scenarios: TOML files describing one test of the single-muscle rig, loaded strictly.

A rig scenario holds one :class:`~pamsim.params.RigParams` in a ``[rig]`` table (the
paper's Section III: a vertical muscle, a load resting on a stop at the muscle's
rest length, a valve opened to supply at t = 0)::

    schema_version = 1
    description = "Paper Section III, first muscle, first test"
    [rig]
    name = "30 kg at 4 bar gauge"
    load_kg = 30.0
    duration_s = 1.0
    [rig.muscle]             # MuscleParams
    radius_mm = 7.0
    [rig.pneumatics]         # PneumaticParams (absolute pressures)
    supply_pressure_bar_abs = 5.0
    [rig.valve]              # ValveParams
    max_area_mm2 = 10.0

and, optionally, ``[rig.regulator]`` (a pressure regulator feeding the muscle instead of
the valve), ``[rig.hysteresis]`` and ``[rig.creep]`` (:mod:`pamsim.params.rig`); the load's
preload, spring and stop are keys of ``[rig]``.

Omitted keys take the defaults of :class:`~pamsim.params.RigParams`, *including*
inside a table that is given (see :class:`~pamsim.params.RigParams`). An unknown key,
a wrong type or an out-of-range value raises :class:`~pamsim.scenarios.ConfigError`
naming the field, its unit and its allowed range. :func:`dump_rig_scenario` writes
every parameter back, commented, in a form :func:`load_rig_scenario` accepts.

A TOML file is a rig scenario when it has a ``[rig]`` table
(:func:`is_rig_scenario_file`); otherwise it is a knee scenario
(:mod:`pamsim.scenarios`).
"""
from __future__ import annotations

from pathlib import Path

from pydantic import ValidationError

from pamsim.config_io import MAX_DESCRIPTION_LENGTH, ConfigError, parse_toml, read_config_text
from pamsim.params import Params, RigParams, quantity
from pamsim.run.rig import paper_rig_tests
from pamsim.scenarios import _split, describe_error, toml_section, toml_value

RIG_SCHEMA_VERSION = 1


class RigScenario(Params):
    """One test of the single-muscle rig, as read from a rig scenario file."""

    schema_version: int = quantity(RIG_SCHEMA_VERSION, "-", "Version of the rig scenario format",
                                   "pamsim", ge=1, le=RIG_SCHEMA_VERSION)
    description: str = quantity("", "-", "What the test is for", "user",
                                max_length=MAX_DESCRIPTION_LENGTH)
    rig: RigParams = RigParams()

    @property
    def name(self) -> str:
        """The test's name (``rig.name``)."""
        return self.rig.name


def validate_rig_scenario(data: dict, source: str = "<dict>") -> RigScenario:
    """Validate a rig scenario given as nested dicts (omitted keys: the rig's defaults).

    Raises
    ------
    ConfigError
        Naming every invalid field, its unit and its allowed range.
    """
    if not isinstance(data.get("rig"), dict):
        raise ConfigError(source, ["rig: required table [rig] is missing (a rig scenario holds "
                                   "the test in [rig], [rig.muscle], [rig.pneumatics], "
                                   "[rig.valve])"])
    try:
        return RigScenario.model_validate(data)
    except ValidationError as error:
        raise ConfigError(source, [describe_error(e, RigScenario)
                                   for e in error.errors()]) from None


def parse_rig_scenario(text: str, source: str = "<string>") -> RigScenario:
    """Validate rig scenario TOML text."""
    return validate_rig_scenario(parse_toml(text, source), source)


def load_rig_scenario(path: str | Path) -> RigScenario:
    """Read and validate a rig scenario TOML file.

    Raises
    ------
    ConfigError
        If the file is missing, is not valid TOML, or any value is invalid.
    """
    return parse_rig_scenario(read_config_text(path), source=str(path))


def is_rig_scenario_file(path: str | Path) -> bool:
    """Whether a TOML file is a rig scenario (has a ``[rig]`` table).

    Raises
    ------
    ConfigError
        If the file cannot be read or is not valid TOML.
    """
    return "rig" in parse_toml(read_config_text(path), str(path))


def dump_rig_scenario(scenario: RigScenario, sources: dict[str, str] | None = None) -> str:
    """Every parameter of a rig scenario as commented TOML, which :func:`load_rig_scenario`
    accepts.

    ``sources`` is ``{dotted key: text}`` (``"rig.muscle.viscous_friction_Ns"``): where a
    value came from, written instead of the default's reasoning.
    """
    from pamsim.laws.iso6358 import DM3_PER_S_BAR

    rig = scenario.rig
    lines = ["# pamsim rig scenario: every parameter written out, with its unit and source.",
             "# Values derived from others are comments; set one to override its derivation.",
             f"schema_version = {scenario.schema_version}",
             f"description = {toml_value(scenario.description)}"]
    derived = {}
    if rig.valve.sonic_conductance_dm3_s_bar is None:
        derived["rig.valve.sonic_conductance_dm3_s_bar"] = (
            rig.valve.sonic_conductance / DM3_PER_S_BAR,
            "derived: the conductance whose choked flow equals the orifice's, from "
            "max_area_mm2 and discharge_coefficient")
    for section in ("rig", "rig.muscle", "rig.pneumatics", "rig.valve", "rig.regulator",
                    "rig.hysteresis", "rig.creep"):
        model = rig if section == "rig" else getattr(rig, section.split(".")[1])
        if model is None:  # an empty optional table is left out
            continue
        lines += toml_section(section, model, derived=_split(derived, section),
                              sources=_split(sources, section))
    return "\n".join(lines) + "\n"


def paper_rig_scenarios() -> dict[str, RigScenario]:
    """The three tests of the paper's Section III (:func:`pamsim.run.rig.paper_rig_tests`) as
    scenarios, keyed by the stem of their example file (``rig_30kg_4bar`` ...)."""
    stems = ("rig_30kg_4bar", "rig_20kg_3bar", "rig_1p5kg_5bar")
    return {stem: RigScenario(description=f"Paper Section III: {test.name}", rig=test)
            for stem, test in zip(stems, paper_rig_tests())}
