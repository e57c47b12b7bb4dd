"""Refused set-points: which set-point a refusal names, and the stop it asks for.

Set-points are sent without waiting for their reply; a controller that refuses
one (``ERR`` to ``LSP`` or ``SP``: a step beyond its following-error limit, a
record out of order or already due, a value it cannot take) has not got the
motion the host is streaming. The first refusal of any controller stops the
motion, ``setpoint_refused``, naming the controller, the command, the drive's
code and text, and when the set-point was due. Pure functions of their inputs,
as in :mod:`~hw_adapter.execution.supervision`: the loops hand them what the
links kept (:meth:`~hw_adapter.link.Link.take_refusal`) and what they sent.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from hw_adapter.execution.supervision import StopRequest
from hw_adapter.link import SetpointRefusal
from hw_adapter.states import EndReason

__all__ = ["SentSetpoint", "find_sent", "first_refusal", "refusal_stop"]


@dataclass(frozen=True)
class SentSetpoint:
    """One set-point sent to the three controllers.

    Attributes
    ----------
    seqs : tuple of int
        Each controller's sequence number of its frame (3; empty for a set-point
        refused as it was being sent).
    t : float
        Trajectory time it was due at, s from the start of the streamed motion
        (the approach's start when there is one; ``SP``'s ``t_us``).
    plan_t : float
        Plan time, s; NaN for a set-point of an approach or a stop.
    part : str
        ``"plan"``, ``"approach"`` or ``"stop"``.
    """

    seqs: tuple[int, ...]
    t: float
    plan_t: float
    part: str


def first_refusal(
    refusals: Sequence[SetpointRefusal | None],
) -> tuple[int, SetpointRefusal] | None:
    """The refusal that arrived first (the lower motor on a tie), with its motor index.

    Parameters
    ----------
    refusals : sequence of 3 (SetpointRefusal or None)
        What each controller refused since the last look (motor order).
    """
    found = [(r.at, i, r) for i, r in enumerate(refusals) if r is not None]
    if not found:
        return None
    _, motor, refusal = min(found, key=lambda f: (f[0], f[1]))
    return motor, refusal


def find_sent(sent: Iterable[SentSetpoint], motor: int, seq: int | None) -> SentSetpoint | None:
    """The set-point whose frame to ``motor`` had sequence number ``seq`` (the newest such).

    None when ``seq`` is None or no longer among ``sent``.
    """
    if seq is None:
        return None
    found = None
    for s in sent:
        if s.seqs[motor] == seq:
            found = s
    return found


def refusal_stop(
    motor: int, refusal: SetpointRefusal, setpoint: SentSetpoint | None
) -> StopRequest:
    """The stop a refused set-point asks for: ``setpoint_refused``, every fact in the detail.

    Parameters
    ----------
    motor : int
        The refusing controller's motor.
    refusal : SetpointRefusal
    setpoint : SentSetpoint or None
        The set-point refused (:func:`find_sent`; for a synchronous refusal, the
        one being sent); None when it is no longer known.
    """
    frame = "refused before it was sent" if refusal.seq is None else f"frame {refusal.seq}"
    if setpoint is None:
        when = f"({frame}, no longer known)"
    elif setpoint.part == "plan" and math.isfinite(setpoint.plan_t):
        when = f"at plan t = {setpoint.plan_t:.4f} s (trajectory t = {setpoint.t:.4f} s, {frame})"
    else:
        when = f"of the {setpoint.part} at trajectory t = {setpoint.t:.4f} s ({frame})"
    return StopRequest(
        EndReason.SETPOINT_REFUSED,
        f"motor {motor}: controller {refusal.controller} refused set-point {refusal.op} "
        f"{when}: {refusal.code} {refusal.detail}",
    )
