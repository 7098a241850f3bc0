"""The plant protocol: one object that declares a plant's sizes, names and units.

A plant is a module of compiled functions (``rhs_into``, ``measure_into``,
``constrain``, ``check_state``, ``outputs_into``) on a packed parameter vector, and a
:class:`PlantSpec` that says what its vectors hold. What connects to a plant (the
loop's kernels, results, metrics, the oracle, the adapters) reads the spec, in the
spirit of python-control's labelled systems (``nlsys(states=, inputs=, outputs=)``)
and Drake's declared ports: a new plant plugs in by declaring one.

The spec declares:

- ``states``: the flat state vector, each entry a :class:`Signal` (name, SI unit);
- ``commands``: the valve commands the plant takes (its inputs), each in [-1, 1];
- ``measurements``: what a controller's sensors read (``measure_into``);
- ``tracked``: the coordinates a reference drives, each with the state it is, its
  display unit and the columns of the reference rows that carry its value, rate and
  acceleration;
- ``outputs``: derived signals (``outputs_into``), e.g. forces and flows;
- ``failures``: the codes ``check_state`` returns, in words;
- ``layout``: the packed parameter vector (:class:`pamsim.plants.layout.Layout`), or
  None for a plant that packs its vector by hand.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType

from pamsim.plants.layout import Layout


@dataclass(frozen=True)
class Signal:
    """A named entry of a plant's vector, with its SI unit."""

    name: str
    unit: str
    description: str = ""


@dataclass(frozen=True)
class Tracked:
    """A coordinate a reference drives: a state, its display unit, its reference columns.

    Attributes
    ----------
    name : str
        The state's name (e.g. ``"theta"``).
    state : int
        Its index in the state vector.
    display_unit : str
        The unit metrics and plots show it in (e.g. ``"deg"``).
    display_scale : float
        Factor from SI to the display unit.
    columns : tuple of int
        Columns of the reference rows holding its value, rate and acceleration.
    """

    name: str
    state: int
    display_unit: str
    display_scale: float
    columns: tuple[int, int, int]


@dataclass(frozen=True)
class PlantSpec:
    """What a plant's vectors hold (see the module docstring)."""

    kind: str
    module: str
    states: tuple[Signal, ...]
    commands: tuple[Signal, ...]
    measurements: tuple[Signal, ...]
    tracked: tuple[Tracked, ...]
    outputs: tuple[Signal, ...]
    failures: MappingProxyType
    layout: Layout | None
    description: str = ""
    _index: dict = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self):
        names = [s.name for s in self.states]
        for group in ("states", "commands", "measurements", "outputs"):
            seen = [s.name for s in getattr(self, group)]
            if len(set(seen)) != len(seen):
                raise ValueError(f"plant {self.kind!r}: {group} names repeat: {seen}")
        for t in self.tracked:
            if not 0 <= t.state < len(self.states) or names[t.state] != t.name:
                raise ValueError(f"plant {self.kind!r}: tracked {t.name!r} is not state "
                                 f"{t.state} ({names})")
        columns = [c for t in self.tracked for c in t.columns]
        if sorted(columns) != list(range(len(columns))):
            raise ValueError(f"plant {self.kind!r}: the tracked coordinates' reference columns "
                             f"{columns} must number 0 .. {len(columns) - 1} once each")
        object.__setattr__(self, "failures", MappingProxyType(dict(self.failures)))
        object.__setattr__(self, "_index", {s.name: i for i, s in enumerate(self.states)})

    @property
    def n_states(self) -> int:
        return len(self.states)

    @property
    def n_commands(self) -> int:
        return len(self.commands)

    @property
    def n_measurements(self) -> int:
        return len(self.measurements)

    @property
    def tracked_states(self) -> tuple[int, ...]:
        """The tracked coordinates' state indices (the loop's ``TRACKED_STATES``)."""
        return tuple(t.state for t in self.tracked)

    @property
    def tracked_scales(self) -> tuple[float, ...]:
        """Their factors from SI to display units (the loop's ``TRACKED_SCALES``)."""
        return tuple(t.display_scale for t in self.tracked)

    @property
    def n_reference_columns(self) -> int:
        """Columns of the reference rows: value, rate, acceleration per tracked coordinate."""
        return 3 * len(self.tracked)

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states)

    @property
    def state_units(self) -> tuple[str, ...]:
        return tuple(s.unit for s in self.states)

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.outputs)

    @property
    def output_units(self) -> tuple[str, ...]:
        return tuple(s.unit for s in self.outputs)

    def state_index(self, name: str) -> int:
        """Index of the state ``name``; a KeyError lists the states."""
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"plant {self.kind!r} has no state {name!r}; states: "
                           f"{', '.join(self.state_names)}") from None

    def units(self) -> dict[str, str]:
        """SI unit of every state, command, measurement and output, by name."""
        out = {}
        for group in (self.states, self.commands, self.measurements, self.outputs):
            out.update({s.name: s.unit for s in group})
        return out


def signals(names, units, descriptions=None) -> tuple[Signal, ...]:
    """:class:`Signal` s from parallel tuples of names and units (and descriptions)."""
    descriptions = descriptions or ("",) * len(names)
    if not len(names) == len(units) == len(descriptions):
        raise ValueError(f"{len(names)} names, {len(units)} units, {len(descriptions)} "
                         "descriptions")
    return tuple(Signal(n, u, d) for n, u, d in zip(names, units, descriptions))


__all__ = ["PlantSpec", "Signal", "Tracked", "signals"]
