"""A recorded command played back: the open loop as one more controller.

The command table has one row per control instant (the record's sample times,
which the loop visits); at instant ``k`` the controller returns row ``k``, whatever
the measurements. The table is the controller's "gains" vector, flattened a row of the
plant's command vector at a time (two commands for the knee and the rig, one per valve
for the leg), and its state is the index of the next row.
"""
from __future__ import annotations

import numpy as np
from numba import njit

KIND = "table"
#: Any plant: a table row holds every command the plant takes.
PLANTS, COMMANDS_WRITTEN = None, 1
TUNABLE = ()
N_STATES = 1


@njit(cache=True, error_model="numpy")
def update(t, reference, measurement, state, gains, model, command):
    """Row ``state[0]`` of the table, then advance; the last row repeats past the end."""
    width = command.size
    rows = gains.size // width
    k = int(state[0])
    if k >= rows:
        k = rows - 1
    for i in range(width):
        command[i] = gains[width * k + i]
    state[0] += 1.0


def pack(commands, plant=None, width: int = 2) -> np.ndarray:
    """The table as the gain vector: ``commands`` (m + 1,) for one valve or (m + 1, c) for
    c of them, in rows of ``width`` (the plant's command vector: 2 for the knee and the rig)."""
    commands = np.asarray(commands, dtype=np.float64)
    table = np.zeros((commands.shape[0], width))
    if commands.ndim == 1:
        table[:, 0] = commands
    else:
        table[:, : commands.shape[1]] = commands
    return table.ravel()


def initial_state(params=None, reference=None, measurement=None, plant=None) -> np.ndarray:
    """Start at the first row."""
    return np.zeros(N_STATES)
