"""Two results equal to a relative tolerance, field by field (the old-route proofs)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["ATOL", "RTOL", "assert_close"]

RTOL, ATOL = 1e-12, 1e-15
"""Relative tolerance, and the absolute one for zeros."""


def assert_close(a: object, b: object, where: str) -> None:
    """Equal, floats to RTOL (ATOL near zero), through dataclasses, tuples and arrays."""
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        assert type(a) is type(b), where
        for field in dataclasses.fields(a):
            assert_close(getattr(a, field.name), getattr(b, field.name), f"{where}.{field.name}")
    elif isinstance(a, tuple | list):
        assert isinstance(b, tuple | list) and len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_close(x, y, f"{where}[{k}]")
    elif isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for key in a:
            assert_close(a[key], b[key], f"{where}[{key!r}]")
    elif isinstance(a, float) and not isinstance(a, bool):
        assert isinstance(b, float), where
        assert math.isclose(a, b, rel_tol=RTOL, abs_tol=ATOL) or a == b, f"{where}: {a} != {b}"
    elif isinstance(a, np.ndarray):
        np.testing.assert_allclose(a, b, rtol=RTOL, atol=ATOL, err_msg=where)
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"
