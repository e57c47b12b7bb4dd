"""IPOPT's Hessian per solve size, interleaved move by move (``bench_optimal.py --hessians``).

A variant names the Hessian of the coarse solve and of the fine one (and of its
room re-solves): ``"limited-memory"`` (IPOPT's quasi-Newton update, the
planner's default), ``"exact"`` (CasADi's Hessian of the Lagrangian, held by
the compiled library too) or ``"structured"`` (the same Hessian assembled from
per-node and per-interval ones, :mod:`structured_hessian`; compiled C only),
and IPOPT options for both (``"ipopt"``) or for the fine solve and its room
re-solves only (``"fine_ipopt"``, such as a small ``mu_init`` for the warm-started
solve). ``"end_forces": "free"`` leaves the two duplicated end-node forces
unbounded (the first node's incoming and the last one's outgoing ones: the same
equations as their twins, whose bounds hold them; bounds only, the same
libraries). ``"smoothing": w`` builds the problems with the cost's smoothing weight
``w`` instead of ``SMOOTHING`` (their libraries in a cache directory of their own,
``smoothing-<w>`` beside the planner's). Each variant's problems
are built with its Hessian (their own compiled libraries,
``planner.planning.optimal.compiled``) and cached apart from the planner's.

Per plan it prints the outcome (and why a plan fell back), the duration, the
IPOPT iterations (coarse + fine + room), the CPU time per plan and per
iteration, the model's CPU time (IPOPT's evaluations of the compiled functions),
and from IPOPT's per-iteration record the iterations with a Hessian
regularization (an inertia correction: ``regularization_size`` > 0); in all, per variant,
the same summed, and how its durations and outcomes compare with the first
variant's.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from unittest import mock

import casadi as ca
import numpy as np
from structured_hessian import compiled_structured

from planner import Plan, Pose, Robot
from planner.model.limits import Limits
from planner.model.params import RobotParams
from planner.planning.optimal import planner as optimal_planner
from planner.planning.optimal import problem as optimal_problem
from planner.planning.optimal.compiled import cache_dir
from planner.planning.optimal.planner import plan_time_optimal
from planner.planning.optimal.problem import Bounds, Problem

CACHE_ENV = "PLANAR_CACHE_DIR"
ITERATION_KEYS = ("coarse_iterations", "fine_iterations", "room_iterations")
"""A plan's IPOPT iterations in all: the coarse solve, the fine one, the room re-solves."""
HESSIANS = ("limited-memory", "exact", "structured")
"""``structured``: the exact Hessian assembled from per-node ones (:mod:`structured_hessian`,
compiled C only)."""


@dataclass(frozen=True)
class HessianVariant:
    """The Hessian of the coarse and of the fine solves, IPOPT options of both and of the
    fine one only."""

    coarse: str = "limited-memory"
    fine: str = "limited-memory"
    ipopt: tuple[tuple[str, object], ...] = ()
    name: str = ""
    fine_ipopt: tuple[tuple[str, object], ...] = ()
    free_end_forces: bool = False
    smoothing: float | None = None

    @classmethod
    def parse(cls, spec: str | dict[str, Any]) -> HessianVariant:
        """``"exact"`` (both sizes) or ``{"coarse": .., "fine": .., "ipopt": {..},
        "fine_ipopt": {..}, "end_forces": "bounded" | "free", "smoothing": w, "name": ..}``."""
        if isinstance(spec, str):
            spec = {"coarse": spec, "fine": spec}
        coarse = spec.get("coarse", "limited-memory")
        fine = spec.get("fine", "limited-memory")
        for hessian in (coarse, fine):
            if hessian not in HESSIANS:
                raise ValueError(f"Hessian {hessian!r} is not one of {HESSIANS}")
        ipopt = tuple(sorted(spec.get("ipopt", {}).items()))
        fine_ipopt = tuple(sorted(spec.get("fine_ipopt", {}).items()))
        end_forces = spec.get("end_forces", "bounded")
        if end_forces not in ("bounded", "free"):
            raise ValueError(f"end_forces {end_forces!r} is not 'bounded' or 'free'")
        free = end_forces == "free"
        smoothing = spec.get("smoothing")
        if smoothing is not None and "structured" in (coarse, fine):
            raise ValueError("the structured Hessian is built with the planner's SMOOTHING")
        name = spec.get("name") or " ".join(
            [f"{coarse}/{fine}", *(f"{k}={v}" for k, v in ipopt)]
            + [f"fine {k}={v}" for k, v in fine_ipopt]
            + (["end forces free"] if free else [])
            + ([f"smoothing {smoothing:g}"] if smoothing is not None else [])
        )
        smoothing = None if smoothing is None else float(smoothing)
        return cls(coarse, fine, ipopt, name, fine_ipopt, free, smoothing)


@dataclass(eq=False)
class _VariantProblem(Problem):
    """A built problem whose solvers take a variant's Hessian and options, and record."""

    variant_options: tuple[tuple[str, object], ...] = ()
    log: list[dict[str, Any]] = field(default_factory=list)
    free_end_forces: bool = False

    def solver(self, options: tuple[tuple[str, object], ...] = ()) -> Any:
        return _Recorded(super().solver((*self.variant_options, *options)), self.log)

    def bounds(self, *args: Any, **kwargs: Any) -> Bounds:
        bounds = super().bounds(*args, **kwargs)
        if not self.free_end_forces:
            return bounds
        # F (12, n+1) is last in w, column-major: the first node's incoming forces are
        # its first 6 entries, the last node's outgoing ones its last 6.
        lbx, ubx = bounds.lbx.copy(), bounds.ubx.copy()
        first = len(lbx) - 12 * (self.n + 1)
        for ends in (slice(first, first + 6), slice(len(lbx) - 6, len(lbx))):
            lbx[ends], ubx[ends] = -np.inf, np.inf
        return dataclasses.replace(bounds, lbx=lbx, ubx=ubx)


class _Recorded:
    """An IPOPT ``nlpsol`` whose every solve appends its stats to ``log``."""

    def __init__(self, function: ca.Function, log: list[dict[str, Any]]) -> None:
        self._function, self._log = function, log

    def __call__(self, **args: Any) -> Any:
        result = self._function(**args)
        self._log.append(self._function.stats())
        return result

    def stats(self) -> dict[str, Any]:
        return self._function.stats()


_BUILDS: dict[tuple[str, float | None], Any] = {}
"""A problem cache per Hessian and smoothing weight (the planner's is keyed by neither)."""
_PROBLEMS: dict[tuple[Any, ...], _VariantProblem] = {}


def _built(
    params: RobotParams,
    mode: tuple[int, ...],
    limits: Limits,
    n: int,
    hessian: str,
    smoothing: float | None = None,
) -> Problem:
    if hessian == "structured":
        source, shapes = compiled_structured(params, mode, limits, n)
        n_smooth = len(optimal_problem.smooth_bounds(params, mode, Limits())[0])
        structure = optimal_problem.Structure.of(limits)
        return Problem(source, n, structure, n_smooth, shapes, params, mode)
    if (hessian, smoothing) not in _BUILDS:
        build = functools.lru_cache(maxsize=8)(optimal_problem._build.__wrapped__)
        _BUILDS[hessian, smoothing] = build
    with contextlib.ExitStack() as stack:
        stack.enter_context(
            mock.patch.dict(optimal_problem.IPOPT_OPTIONS, {"hessian_approximation": hessian})
        )
        if smoothing is not None:
            # The library key does not hold the weight: a cache directory of its own.
            directory = cache_dir().parent / f"smoothing-{smoothing:g}"
            stack.enter_context(mock.patch.object(optimal_problem, "SMOOTHING", smoothing))
            stack.enter_context(mock.patch.dict(os.environ, {CACHE_ENV: str(directory)}))
        structure = optimal_problem.Structure.of(limits)
        build = _BUILDS[hessian, smoothing]
        return build(params, tuple(int(v) for v in mode), structure, n, False)


@contextlib.contextmanager
def active(variant: HessianVariant, fine: int, log: list[dict[str, Any]]) -> Iterator[None]:
    """The planner's problems with ``variant``'s Hessians (``fine`` intervals and more take
    its fine one, fewer its coarse one), every solve's IPOPT stats appended to ``log``."""

    def cached(
        params: RobotParams, mode: Any, limits: Limits, n: int, condensed: bool = False
    ) -> Problem:
        assert not condensed
        hessian = variant.fine if n >= fine else variant.coarse
        ipopt = (*variant.ipopt, *variant.fine_ipopt) if n >= fine else variant.ipopt
        key = (hessian, ipopt, variant.free_end_forces, variant.smoothing, n)
        if key not in _PROBLEMS:
            base = _built(params, mode, limits, n, hessian, variant.smoothing)
            fields = {f.name: getattr(base, f.name) for f in dataclasses.fields(Problem)}
            fields.pop("_solvers")
            approximation = "exact" if hessian == "structured" else hessian
            options = (("hessian_approximation", approximation), *ipopt)
            _PROBLEMS[key] = _VariantProblem(
                **fields, variant_options=options, free_end_forces=variant.free_end_forces
            )
        problem = _PROBLEMS[key]
        problem.log = log
        return problem

    with mock.patch.object(optimal_planner, "cached_problem", cached):
        yield


@dataclass
class _Total:
    iterations: int = 0
    cpu: float = 0.0
    model_cpu: float = 0.0
    optimal: int = 0
    regularized: int = 0
    durations: dict[str, float] = field(default_factory=dict)
    methods: dict[str, str] = field(default_factory=dict)


def _cell(plan: Plan, cpu: float, log: list[dict[str, Any]]) -> tuple[str, int, float]:
    s = plan.stats
    its = [int(s.get(key, 0)) for key in ITERATION_KEYS]
    regularized = 0
    model_cpu = 0.0
    for stats in log:
        sizes = stats.get("iterations", {}).get("regularization_size", [])
        regularized += sum(1 for r in sizes[1:] if r > 0)
        model_cpu += sum(float(v) for k, v in stats.items() if k.startswith("t_proc_nlp"))
    line = (f"{plan.method[:7]} {plan.duration:.7f} s {its[0]}+{its[1]}+{its[2]} it "
            f"CPU {cpu:.2f} s ({cpu / max(1, sum(its)) * 1e3:.1f} ms/it, model "
            f"{model_cpu:.2f} s) regularized {regularized} {s.get('model')}")  # fmt: skip
    if "optimal_failure" in s:
        line += f" [{s['optimal_failure'][:160]}]"
    return line, regularized, model_cpu


def compare(
    robot: Robot,
    variants: list[HessianVariant],
    moves: dict[str, tuple[Pose, Pose]],
    intervals: int,
) -> None:
    """Plan every move with every variant in turn (one warm-up plan per variant first)."""
    totals = [_Total() for _ in variants]
    warm_a, warm_b = next(iter(moves.values()))
    for variant in variants:
        with active(variant, intervals, []):
            plan_time_optimal(robot, warm_a, warm_b, intervals=intervals)
    for name, (a, b) in moves.items():
        print(f"  {name}", flush=True)
        for total, variant in zip(totals, variants, strict=True):
            log: list[dict[str, Any]] = []
            with active(variant, intervals, log):
                c0 = time.process_time()
                plan = plan_time_optimal(robot, a, b, intervals=intervals)
                cpu = time.process_time() - c0
            line, regularized, model_cpu = _cell(plan, cpu, log)
            total.iterations += sum(int(plan.stats.get(key, 0)) for key in ITERATION_KEYS)
            total.cpu += cpu
            total.model_cpu += model_cpu
            total.optimal += plan.method == "optimal"
            total.regularized += regularized
            total.durations[name] = plan.duration
            total.methods[name] = plan.method
            print(f"    {variant.name:40s} {line}", flush=True)
    first = totals[0]
    for total, variant in zip(totals, variants, strict=True):
        lost = [k for k, m in total.methods.items() if first.methods[k] == "optimal" != m]
        both = [k for k, m in total.methods.items() if m == first.methods[k] == "optimal"]
        worst = max((abs(total.durations[k] - first.durations[k]) for k in both), default=0.0)
        print(f"  {variant.name}: {total.iterations} iterations (coarse + fine + room), CPU "
              f"{total.cpu:.1f} s ({total.cpu / max(1, total.iterations) * 1e3:.1f} ms/it; "
              f"model {total.model_cpu:.1f} s), {total.optimal} of {len(moves)} optimal, "
              f"{total.regularized} regularized iterations; against the first: {len(lost)} "
              f"optimal turned fallback {lost or ''}, durations within {worst:.1e} s")  # fmt: skip


@dataclass
class SolveLog:
    """IPOPT's own record of one solve (its output file at ``file_print_level`` 6)."""

    iterations: int = 0
    restoration: int = 0
    regularized: int = 0
    factorizations: int = 0
    line_search_trials: int = 0

    @classmethod
    def read(cls, text: str) -> SolveLog:
        """Count the iterations, the restoration-phase ones (``r``), those with a Hessian
        regularization (``lg(rg)`` set), the factorizations (``Number of trial
        factorizations performed``) and the line-search trials (``ls``)."""
        log = cls()
        for line in text.splitlines():
            parts = line.split()
            if line.startswith("Number of trial factorizations performed:"):
                log.factorizations += int(parts[-1])
            elif (
                len(parts) >= 10
                and parts[0].rstrip("r").isdigit()
                and parts[0] != "0"
                and parts[9].isdigit()
            ):  # an iteration's line (IPOPT may append flags such as "Nhj")
                log.iterations += 1
                log.restoration += parts[0].endswith("r")
                log.regularized += parts[6] != "-"
                log.line_search_trials += int(parts[9])
        return log


def breakdown(
    robot: Robot,
    variants: list[HessianVariant],
    moves: dict[str, tuple[Pose, Pose]],
    intervals: int,
    directory: Path,
) -> None:
    """Each variant's last solve per move (the fine one, or its last room re-solve) as IPOPT
    records it: factorizations per iteration, regularized and restoration iterations,
    line-search trials. Not timed (IPOPT writes a detailed log)."""
    directory.mkdir(parents=True, exist_ok=True)
    for name, (a, b) in moves.items():
        for k, variant in enumerate(variants):
            path = directory / f"{k}-{name.replace(' ', '_')}.txt"
            logged = dataclasses.replace(
                variant,
                ipopt=(*variant.ipopt, ("file_print_level", 6), ("output_file", str(path))),
            )
            with active(logged, intervals, []):
                plan = plan_time_optimal(robot, a, b, intervals=intervals)
            s = SolveLog.read(path.read_text())
            print(f"  {name:20s} {variant.name:40s} {plan.method[:7]} last solve: "
                  f"{s.iterations} it ({s.restoration} restoration), {s.factorizations} "
                  f"factorizations ({s.factorizations / max(1, s.iterations):.2f} per it), "
                  f"{s.regularized} regularized, {s.line_search_trials} line-search trials",
                  flush=True)  # fmt: skip
