"""Air drawn from the supply over a run, in kilograms and in normal litres (ANR).

A 5/3 closed-centre valve connects each muscle either to the supply or to the
exhaust (:mod:`pamsim.laws.valve`): with opening ``u > 0`` the flexor fills from the
supply and the extensor vents, ``u < 0`` the reverse. Over a control period in which a
muscle is connected to the supply, every gram that enters it comes from the supply,
so the air drawn is the change of the run's quadrature state ``air_in_<muscle>`` (the
net air mass that has flowed into the muscle) over the periods the muscle is on the
supply side, summed. A muscle squeezed above supply pressure while connected pushes air
back into the supply line; that counts as negative use.

For an ideal valve the opening is the command, constant over each period, and the
sum is exact (to the integration of ``air_in``). With an opening lag the spool can cross
the centre inside a period; such a period is attributed by its mean opening.

Normal litres are litres of air at the standard reference atmosphere of ISO 8778
(ANR: 20 degC, 100 kPa, 65 % relative humidity, density 1.185 kg/m^3), the unit of valve
catalogues' flow in l/min (ANR) that :mod:`pamsim.laws.iso6358` uses:
``1 NL = 1.185e-3 kg``.

References
----------
.. [1] ISO 8778:2003, Pneumatic fluid power - Standard reference atmosphere.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pamsim.laws.iso6358 import ANR_DENSITY
from pamsim.metrics import air_drawn, interval_openings
from pamsim.plants.knee import VALVE_TIME_CONSTANT

#: Mass of one normal litre of air at ISO 8778 reference conditions [kg].
KG_PER_NORMAL_LITRE = ANR_DENSITY * 1.0e-3


@dataclass(frozen=True)
class AirUse:
    """Air drawn from the supply by each muscle over a run [kg]."""

    flexor_kg: float
    extensor_kg: float

    @property
    def total_kg(self) -> float:
        """Both muscles [kg]."""
        return self.flexor_kg + self.extensor_kg

    @property
    def total_normal_litres(self) -> float:
        """Both muscles [NL, ISO 8778 ANR]."""
        return self.total_kg / KG_PER_NORMAL_LITRE


def air_use(result) -> AirUse:
    """Air drawn from the supply over a closed- or open-loop run.

    Parameters
    ----------
    result : SimulationResult
        A run of the knee; uses ``air_in_flexor``, ``air_in_extensor``, ``command``
        and, for a valve with an opening lag, ``valve_opening``.

    Returns
    -------
    AirUse
    """
    states = np.column_stack([result["valve_opening"], result["valve_opening_extensor"]])
    command = result["command"]
    # a 5/3 valve has one command; the second column is read only for a 3/3 pair
    second = result["command_extensor"] if result.two_valves else np.zeros_like(command)
    commands = np.column_stack([command, second])
    # each command is held from its instant on, over the interval that follows
    openings = interval_openings(states[:-1], states[1:], commands[:-1],
                                 result.params[VALVE_TIME_CONSTANT] > 0.0)
    air_in = np.column_stack([result["air_in_flexor"], result["air_in_extensor"]])
    return AirUse(*air_drawn(air_in, openings, result.two_valves))
