"""Comparing two code paths that compute the same law with different instructions.

A compiled law (numba, LLVM) may contract ``a * b + c`` into one fused multiply-add
where numpy rounds twice, and the choice depends on the CPU: bit-identity holds only
where the same code runs. Elsewhere the tests state their tolerance in units in the
last place (ulps) of the compared quantity's scale.
"""
from __future__ import annotations

import numpy as np


def assert_within_ulps(got, expected, ulps: int, scale: float | None = None, err_msg: str = ""):
    """``|got - expected| <= ulps * spacing(scale)`` elementwise, zeros matching zeros.

    ``scale`` is the magnitude the law's terms have (default: the largest ``|expected|``),
    so that a difference of the last bit of a large term, left over after cancellation
    in a small result, counts as what it is. Exact zeros (a slack muscle, a closed
    valve) must be exact in both.
    """
    got, expected = np.asarray(got, dtype=float), np.asarray(expected, dtype=float)
    assert got.shape == expected.shape, err_msg
    np.testing.assert_array_equal(got == 0.0, expected == 0.0, err_msg=f"{err_msg}: zeros")
    if scale is None:
        scale = float(np.max(np.abs(expected))) if expected.size else 0.0
    tolerance = ulps * np.spacing(scale)
    worst = float(np.max(np.abs(got - expected))) if got.size else 0.0
    assert worst <= tolerance, (f"{err_msg}: differ by {worst:.3g}, more than {ulps} ulps "
                                f"of {scale:.6g} ({tolerance:.3g})")
