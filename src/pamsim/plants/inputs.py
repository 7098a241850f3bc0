"""A plant's input ``u`` from the array of commands the loop applies.

The loop passes ``u`` to the step as a tuple, by value, so that the compiled step keeps
it in registers; each plant names, as its ``inputs_of``, the function that builds it.
"""
from numba import njit


@njit(cache=True, error_model="numpy", inline="always")
def two_commands(applied):
    """``(applied[0], applied[1])``: a plant of two valve commands (the knee's 3/3 pair or
    its 5/3 valve with the second unused; the rig's valve or regulator)."""
    return (applied[0], applied[1])
