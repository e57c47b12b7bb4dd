"""What the platform carries: a tool or a part, as a rigid body fixed to K.

A :class:`Payload` is given by its mass, its centre of mass in the platform
frame K and its inertia about that centre of mass, in K. ``None`` stands for
no payload everywhere (``RobotParams.payload``, ``Robot.with_payload``): a
payload's mass is positive. The dynamics treat the platform and its payload as
one rigid body (:func:`planner.model.rigid_body.combine_rigid_bodies`).

JSON form (:meth:`Payload.to_dict`), SI units named in the keys::

    {"mass_kg": 0.2, "com_m": [0.0, 0.0, 0.03],
     "inertia_kg_m2": [[1e-4, 0, 0], [0, 1e-4, 0], [0, 0, 1e-4]]}
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from planner.errors import ParameterError
from planner.model.rigid_body import RigidBody

__all__ = [
    "COM_BOUND",
    "INERTIA_RTOL",
    "Payload",
    "PayloadError",
    "PayloadRule",
    "describe_payload",
    "payload_differences",
]

INERTIA_RTOL = 1e-9
"""Relative tolerance of the inertia checks, times the largest principal moment
(the largest absolute entry for the symmetry check): asymmetry, a negative
principal moment, and a principal moment above the sum of the other two are
accepted up to this much, as the rounding of a matrix computed elsewhere."""


COM_BOUND = 1.0
"""Farthest a payload's centre of mass may be from K*, m (``|com|``).

A centre of mass lies inside the convex hull of its body, so a payload whose
centre of mass is over 1 m from K* reaches at least 1 m from the platform.
The paper's robot holds its platform by joints 0.06 m from K* on links of
0.2 m: K* never rises more than 0.26 m above a table of 0.93 x 0.66 m (half
diagonal 0.57 m). A body reaching 1 m from it, four times the robot's
height and past every edge of the table, is no payload of this robot;
the centre of mass of a real part is centimetres from K*. Millimetres typed
as metres land far above the bound (30 mm read as 30 m), which is what the
bound is for; the message says so.
"""


class PayloadRule(StrEnum):
    """The rule a payload field broke (the value is what the API shows)."""

    NUMBER = "number"
    FINITE = "finite"
    POSITIVE = "positive"
    SHAPE = "shape"
    SYMMETRIC = "symmetric"
    POSITIVE_SEMIDEFINITE = "positive_semidefinite"
    TRIANGLE_INEQUALITY = "triangle_inequality"
    NOT_METRES = "not_metres"
    KNOWN_KEYS = "known_keys"
    REQUIRED = "required"


class PayloadError(ParameterError):
    """A payload field breaks a rule.

    Attributes
    ----------
    field : str
        ``"mass"``, ``"com"`` or ``"inertia"`` (or the offending JSON key).
    rule : PayloadRule
        The rule broken.
    name : str
        ``"payload.<field>"`` (as :class:`ParameterError` names parameters).
    key : str
        The field's key in the JSON form (``"mass_kg"``, ``"com_m"``,
        ``"inertia_kg_m2"``; ``field`` itself otherwise).
    reason : str
        The message without the ``payload.<field>: `` prefix (what the API
        shows after ``payload.<key>: ``).
    """

    def __init__(self, field: str, rule: PayloadRule, message: str) -> None:
        super().__init__(f"payload.{field}", message)
        self.field = field
        self.rule = rule
        self.key = _FIELD_KEYS.get(field, field)
        self.reason = message


_KEYS = {"mass_kg": "mass", "com_m": "com", "inertia_kg_m2": "inertia"}
_FIELD_KEYS = {f: key for key, f in _KEYS.items()}


@dataclass(frozen=True, eq=False)
class Payload(RigidBody):
    """A rigid payload fixed to the platform (validated; compared by value).

    Parameters
    ----------
    mass : float
        kg, positive and finite.
    com : array_like, shape (3,)
        Centre of mass in the platform frame K, from K*, m; finite and at most
        :data:`COM_BOUND` (1 m) from K* (farther is millimetres typed as
        metres, and the message says so).
    inertia : array_like, shape (3, 3), optional
        Inertia about the payload's own centre of mass, in K, kg m^2: symmetric,
        positive semi-definite, with principal moments meeting the triangle
        inequality (each at most the sum of the other two), all within
        :data:`INERTIA_RTOL`. Zero (a point mass) when omitted. Stored
        symmetrized, ``(I + I^T) / 2``.

    Raises
    ------
    PayloadError
        Naming the field and the rule, with the offending value.

    Examples
    --------
    >>> part = Payload(0.2, [0.0, 0.0, 0.03])
    >>> Payload.from_dict(part.to_dict()) == part
    True
    """

    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "mass", _check_mass(self.mass))
        set_(self, "com", _check_com(self.com))
        set_(self, "inertia", _check_inertia(self.inertia))
        super().__post_init__()

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Payload):
            return NotImplemented
        return (
            self.mass == other.mass
            and bool(np.array_equal(self.com, other.com))
            and bool(np.array_equal(self.inertia, other.inertia))
        )

    def __hash__(self) -> int:
        return hash((self.mass, self.com.tobytes(), self.inertia.tobytes()))

    def __repr__(self) -> str:
        return (
            f"Payload(mass={self.mass!r}, com={self.com.tolist()!r}, "
            f"inertia={self.inertia.tolist()!r})"
        )

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form: ``{"mass_kg", "com_m", "inertia_kg_m2"}`` (floats and lists)."""
        return {
            "mass_kg": self.mass,
            "com_m": self.com.tolist(),
            "inertia_kg_m2": self.inertia.tolist(),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, object]) -> Payload:
        """Inverse of :meth:`to_dict`; ``inertia_kg_m2`` may be omitted (a point mass).

        Raises
        ------
        PayloadError
            Not a mapping, an unknown or a missing key, or a field breaking its rule.
        """
        if not isinstance(data, Mapping):
            raise PayloadError(
                "payload", PayloadRule.SHAPE, f"must be an object, got {type(data).__name__}"
            )
        unknown = sorted(set(data) - set(_KEYS))
        if unknown:
            raise PayloadError(
                unknown[0], PayloadRule.KNOWN_KEYS, f"is not a payload key (known: {sorted(_KEYS)})"
            )
        for key in ("mass_kg", "com_m"):
            if key not in data:
                raise PayloadError(_KEYS[key], PayloadRule.REQUIRED, f"{key} is required")
        if "inertia_kg_m2" in data:
            return cls(data["mass_kg"], data["com_m"], data["inertia_kg_m2"])  # type: ignore[arg-type]
        return cls(data["mass_kg"], data["com_m"])  # type: ignore[arg-type]


def _as_array(name: str, value: object, shape: tuple[int, ...]) -> np.ndarray:
    if isinstance(value, str | bytes | bool):
        raise PayloadError(name, PayloadRule.NUMBER, f"must be numbers, got {value!r}")
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise PayloadError(name, PayloadRule.NUMBER, f"must be numbers, got {value!r}") from None
    if a.shape != shape:
        raise PayloadError(name, PayloadRule.SHAPE, f"must have shape {shape}, got {a.shape}")
    if not np.isfinite(a).all():
        raise PayloadError(name, PayloadRule.FINITE, f"must be finite, got {a.tolist()}")
    return a


def _check_mass(value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise PayloadError("mass", PayloadRule.NUMBER, f"must be a number in kg, got {value!r}")
    m = float(value)
    if not math.isfinite(m):
        raise PayloadError("mass", PayloadRule.FINITE, f"must be finite, got {m} kg")
    if m <= 0:
        raise PayloadError(
            "mass", PayloadRule.POSITIVE, f"must be positive, got {m} kg (no payload is None)"
        )
    return m


def _check_com(value: object) -> np.ndarray:
    c = _as_array("com", value, (3,))
    distance = float(np.linalg.norm(c))
    if distance > COM_BOUND:
        shown = ", ".join(f"{v:g}" for v in c)
        in_m = ", ".join(f"{v / 1000:g}" for v in c)
        raise PayloadError(
            "com",
            PayloadRule.NOT_METRES,
            f"the centre of mass is in metres: [{shown}] is {distance:g} m from K*, more than "
            f"{COM_BOUND:g} m (if [{shown}] is in mm, it is [{in_m}] m); a payload is fixed "
            "to a platform whose joints are 0.06 m from K*, on 0.2 m links above a "
            "0.93 x 0.66 m table",
        )
    return c


def _check_inertia(value: object) -> np.ndarray:
    i = _as_array("inertia", value, (3, 3))
    scale = float(np.abs(i).max())
    asym = float(np.abs(i - i.T).max())
    if asym > INERTIA_RTOL * scale:
        raise PayloadError(
            "inertia",
            PayloadRule.SYMMETRIC,
            f"must be symmetric: largest |I - I^T| entry {asym:.3g} kg m^2 exceeds "
            f"{INERTIA_RTOL:g} of the largest entry {scale:.3g}",
        )
    i = 0.5 * (i + i.T)
    moments = np.linalg.eigvalsh(i)  # ascending
    tol = INERTIA_RTOL * max(float(moments[-1]), 0.0)
    if moments[0] < -tol:
        raise PayloadError(
            "inertia",
            PayloadRule.POSITIVE_SEMIDEFINITE,
            f"must be positive semi-definite: principal moments {moments.tolist()} kg m^2",
        )
    excess = float(moments[-1] - moments[0] - moments[1])
    if excess > tol:
        raise PayloadError(
            "inertia",
            PayloadRule.TRIANGLE_INEQUALITY,
            f"principal moments {moments.tolist()} kg m^2 break the triangle inequality: "
            f"the largest exceeds the sum of the other two by {excess:.3g} kg m^2 "
            f"(tolerance {INERTIA_RTOL:g} of the largest)",
        )
    return i


def describe_payload(payload: Payload | None) -> str:
    """A payload in words: ``"0.2 kg at [0, 0, 0.03] m in K"``; ``"none"`` for no payload."""
    if payload is None:
        return "none"
    com = ", ".join(f"{v:.6g}" for v in payload.com)
    return f"{payload.mass:.6g} kg at [{com}] m in K"


def payload_differences(planned: Payload | None, expected: Payload | None) -> tuple[str, ...]:
    """What differs between two payloads, field by field, with both values; empty if equal.

    ``None`` (no payload) compares as zero mass, centre of mass and inertia.
    Equality is exact, as :meth:`Payload.__eq__` (a payload survives its JSON
    form unchanged).

    Parameters
    ----------
    planned, expected : Payload or None
        The first named "planned", the second "expected" in the sentences.

    Returns
    -------
    tuple of str
        For example ``("mass 0.2 kg planned, 0 kg expected (by 0.2 kg)",
        "centre of mass [0, 0, 0.03] m planned, [0, 0, 0] m expected (by 0.03 m)")``.
    """
    if planned == expected:
        return ()
    zero = (0.0, np.zeros(3), np.zeros((3, 3)))
    a = zero if planned is None else (planned.mass, planned.com, planned.inertia)
    b = zero if expected is None else (expected.mass, expected.com, expected.inertia)

    def vector(v: np.ndarray) -> str:
        return "[" + ", ".join(f"{x:.6g}" for x in np.ravel(v)) + "]"

    out = []
    if a[0] != b[0]:
        out.append(
            f"mass {a[0]:.6g} kg planned, {b[0]:.6g} kg expected (by {abs(a[0] - b[0]):.6g} kg)"
        )
    if not np.array_equal(a[1], b[1]):
        by = float(np.linalg.norm(a[1] - b[1]))
        out.append(
            f"centre of mass {vector(a[1])} m planned, {vector(b[1])} m expected (by {by:.6g} m)"
        )
    if not np.array_equal(a[2], b[2]):
        by = float(np.abs(a[2] - b[2]).max())
        out.append(
            f"inertia {vector(a[2])} kg m^2 planned, {vector(b[2])} kg m^2 expected "
            f"(by up to {by:.6g} kg m^2)"
        )
    return tuple(out)
