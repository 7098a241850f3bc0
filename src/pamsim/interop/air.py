"""Air drawn from the supply, one control period (or communication step) at a time.

The step-wise adapters (the Gymnasium environments, the FMU) see a run one period at a
time; :func:`supply_draw` counts each period's air by the rule
:func:`pamsim.metrics.air_drawn` applies to a whole run, so the totals agree.
"""
from __future__ import annotations

import numpy as np

from pamsim.metrics import interval_openings, on_supply
from pamsim.plants import knee

AIR = slice(knee.AIR_FLEXOR, knee.AIR_EXTENSOR + 1)
OPENINGS = slice(knee.VALVE, knee.VALVE_2 + 1)


def supply_draw(air_before, openings_before, x, applied, p) -> np.ndarray:
    """Air mass drawn from the supply over one control period by each of N runs [kg].

    The rule of :func:`pamsim.metrics.air_drawn`, one period at a time: a muscle's net
    inflow counts while the valve connects it to the supply (:func:`~pamsim.metrics.on_supply`
    over :func:`~pamsim.metrics.interval_openings`); air pushed back into the supply counts
    as negative.

    Parameters
    ----------
    air_before, openings_before : ndarray (N, 2)
        ``air_in_*`` [kg] and ``valve_opening*`` [-] at the start of the period.
    x : ndarray (N, 8)
        States at its end.
    applied : ndarray (N, 2)
        The commands the valves received over it.
    p : ndarray (N, n_params)
        Packed plants.
    """
    openings = interval_openings(openings_before, x[:, OPENINGS], applied,
                                 p[:, knee.VALVE_TIME_CONSTANT] > 0.0)
    supplied = on_supply(openings, p[:, knee.VALVE_LAYOUT] == knee.THREE_THREE_PAIR)
    gained = x[:, AIR] - air_before
    return np.where(supplied[:, 0], gained[:, 0], 0.0) + np.where(supplied[:, 1], gained[:, 1], 0.0)
