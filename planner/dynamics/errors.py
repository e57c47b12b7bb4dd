"""Exceptions of :mod:`planner.dynamics`, under :class:`planner.errors.PlanarRobotError`."""

from __future__ import annotations

from planner.errors import PlanarRobotError

__all__ = ["DynamicsError", "DynamicsInputError", "SimulationError", "SingularDynamicsError"]


class DynamicsError(PlanarRobotError):
    """Base class of the dynamics errors."""


class DynamicsInputError(DynamicsError, ValueError):
    """A twist, acceleration or path derivative has the wrong shape or is not finite.

    Attributes
    ----------
    name : str
        The argument at fault.
    """

    def __init__(self, name: str, message: str) -> None:
        super().__init__(f"{name}: {message}")
        self.name = name


class SingularDynamicsError(DynamicsError, ValueError):
    """The dynamics is undefined at some samples.

    Either a link cannot reach its platform joint (no inverse kinematics) or
    ``J^T`` is singular (an inverse singularity: the motor forces are unbounded).

    Attributes
    ----------
    indices : tuple of int
        Batch indices of the failing samples (0 for a single sample).
    batch_size : int
        Number of samples asked for.
    """

    def __init__(self, indices: tuple[int, ...], batch_size: int) -> None:
        self.indices = indices
        self.batch_size = batch_size
        shown = ", ".join(str(i) for i in indices[:10])
        more = f" (and {len(indices) - 10} more)" if len(indices) > 10 else ""
        super().__init__(
            f"dynamics undefined (unreachable pose or inverse singularity) at "
            f"{len(indices)} of {batch_size} samples: {shown}{more}"
        )


class SimulationError(DynamicsError, RuntimeError):
    """The forward-dynamics integration failed.

    Attributes
    ----------
    time : float
        Time reached when it failed, s.
    """

    def __init__(self, time: float, message: str) -> None:
        super().__init__(f"simulation failed at t = {time:.6g} s: {message}")
        self.time = time
