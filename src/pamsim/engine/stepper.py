"""One explicit Runge-Kutta step of a plant, for any Butcher tableau given as arrays.

This is the generic stepper: it reads the tableau's coefficients from arrays, so
it runs any tableau (:class:`~pamsim.engine.tableau.ButcherTableau`). For the
built-in tableaus :mod:`pamsim.engine.codegen` writes the same arithmetic out
with the coefficients as literals; both have the signature of :func:`rk_step`.

The block between ``# <bindings>`` and ``# </bindings>`` names the plant whose
right-hand side is stepped; the kernel generator replaces it to bind another
plant (or flow law), so this file is the one source of the generic stepper.
"""
import numpy as np  # noqa: F401  (used by the rendered kernels)
from numba import njit

# <bindings>
from pamsim.plants.knee import N_STATES, rhs_into

# </bindings>


@njit(cache=True, error_model="numpy")
def rk_step(t, x, u, p, dt, a, b, c, stages, x_stage, x_new):
    """One step of size ``dt`` from state ``x`` under the held input ``u``.

    Parameters
    ----------
    t : float
        Time at the start of the step [s].
    x : ndarray (n,)
        State at ``t``.
    u : ndarray
        Plant input, held over the step.
    p : ndarray
        Packed plant parameters.
    dt : float
        Step [s].
    a, b, c : ndarray
        The tableau (zero weights are skipped).
    stages : ndarray (s, n)
        Work array for the stage derivatives.
    x_stage : ndarray (n,)
        Work array for the stage states.
    x_new : ndarray (n,)
        Output: the state at ``t + dt``.
    """
    s = b.size
    n = N_STATES
    for i in range(s):
        for k in range(n):
            x_stage[k] = x[k]
        for j in range(i):
            w = a[i, j]
            if w != 0.0:
                w = dt * w
                for k in range(n):
                    x_stage[k] += w * stages[j, k]
        rhs_into(t + c[i] * dt, x_stage, u, p, stages[i])
    for k in range(n):
        x_new[k] = x[k]
    for i in range(s):
        w = b[i]
        if w != 0.0:
            w = dt * w
            for k in range(n):
                x_new[k] += w * stages[i, k]
