"""Drive units: positions in counts, velocities in counts/s, forces in per mille of rated.

CiA 402 positions travel as signed 32-bit "position units". The adapter's
position unit is ``1 / counts_per_m`` m (0.1 um by default), so that one
INT32 spans +-214 m at 1e7 counts/m; velocities are position units per
second, accelerations per second squared, and forces the drive's own per
mille of its rated force (0x6072 against 0x6076). The force feed-forward
0x60B2 is a signed 16-bit value in the same per mille unless the URL gives
another factor (``force_offset_per_n``): :func:`force_offset`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = [
    "DEFAULT_COUNTS_PER_M",
    "INT16_MAX",
    "INT32_MAX",
    "Scale",
    "ScaleError",
    "force_offset",
    "per_mille_per_n",
]

DEFAULT_COUNTS_PER_M = 1e7
INT16_MAX = 2**15 - 1
INT32_MAX = 2**31 - 1


class ScaleError(ValueError):
    """A value does not fit the drive's units (beyond INT32, or not finite).

    Attributes
    ----------
    what : str
        The quantity, e.g. ``"target position"``.
    value : float
        In SI units.
    """

    def __init__(self, what: str, value: float, detail: str) -> None:
        super().__init__(f"{what} {value!r}: {detail}")
        self.what = what
        self.value = value


@dataclass(frozen=True)
class Scale:
    """Conversion between SI units and a drive's units, for one axis.

    Attributes
    ----------
    counts_per_m : float
        Position units per metre (> 0).
    """

    counts_per_m: float = DEFAULT_COUNTS_PER_M

    def __post_init__(self) -> None:
        if not (math.isfinite(self.counts_per_m) and self.counts_per_m > 0):
            raise ValueError(f"counts per metre must be positive, got {self.counts_per_m}")

    @property
    def resolution(self) -> float:
        """One position unit, m."""
        return 1.0 / self.counts_per_m

    def counts(self, metres: float, what: str = "position") -> int:
        """A position (m) or velocity (m/s) or acceleration (m/s^2) in drive units, rounded.

        Raises
        ------
        ScaleError
            Not finite, or beyond a signed 32-bit value.
        """
        x = float(metres) * self.counts_per_m
        if not math.isfinite(x):
            raise ScaleError(what, float(metres), "not finite")
        c = round(x)
        if abs(c) > INT32_MAX:
            raise ScaleError(
                what, float(metres), f"{c} units beyond the INT32 range at {self.counts_per_m:g}/m"
            )
        return c

    def unsigned(self, metres: float, what: str) -> int:
        """A non-negative magnitude in drive units (velocities and decelerations as UNSIGNED32)."""
        c = self.counts(abs(metres), what)
        return max(c, 1)

    def metres(self, counts: float) -> float:
        """Drive units back to SI (m, m/s)."""
        return counts / self.counts_per_m

    @staticmethod
    def per_mille(force: float, rated: float) -> int:
        """``force`` as per mille of ``rated`` (same unit), rounded up, at most 0xFFFF."""
        if not (math.isfinite(force) and math.isfinite(rated) and rated > 0 and force >= 0):
            raise ScaleError("force", force, f"cannot be expressed against a rated value {rated}")
        return min(0xFFFF, math.ceil(1000.0 * force / rated - 1e-9))


def per_mille_per_n(rated_mn: float) -> float:
    """CiA 402's force unit, per mille of a rated force ``rated_mn`` (0x6076, mN), per newton.

    Raises
    ------
    ScaleError
        No positive rated force to scale against.
    """
    if not (math.isfinite(rated_mn) and rated_mn > 0):
        raise ScaleError("rated force", rated_mn, "must be positive to scale the force offset")
    return 1000.0 / (rated_mn * 1e-3)


def force_offset(newtons: float, units_per_n: float) -> int:
    """A force feed-forward (N) in 0x60B2 units (INT16), rounded.

    Raises
    ------
    ScaleError
        Not finite, or beyond the INT16 range.
    """
    x = float(newtons) * units_per_n
    if not math.isfinite(x):
        raise ScaleError("force offset", float(newtons), "not finite")
    c = round(x)
    if abs(c) > INT16_MAX:
        raise ScaleError(
            "force offset",
            float(newtons),
            f"{c} units beyond the INT16 range of 0x60B2 at {units_per_n:g}/N",
        )
    return c
