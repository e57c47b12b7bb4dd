"""The exact Hessian of the Lagrangian assembled from per-node and per-interval ones.

CasADi's Hessian of the unexpanded problem costs 14-18 ms per evaluation at
40 intervals. Here the Lagrangian is split into the terms of one node (Kane's
residuals, motor velocities, accelerations, speeds, the work volume: the
node function's rows, of ``x_k, u_in, u_out, f_k``) and of one interval (the
integration rows and the interior velocity rows, of ``T, x_k, x_k+1, u_k``),
each one's Hessian built in ``SX`` and mapped over the nodes or intervals,
their non-zeros summed into the problem's by a constant sparse matrix, plus the
cost's (quadratic) Hessian. Passed to IPOPT as ``nlpsol``'s ``hess_lag``, and
compiled with the rest of the problem (``bench_optimal.py --hessians
'["structured"]'``): equal to CasADi's Hessian to rounding, 10-12 times
cheaper to evaluate. Measured, not used by the planner (``docs/planning.md``).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from scipy import sparse

from planner.model.limits import Limits
from planner.model.params import RobotParams
from planner.planning.optimal import compiled
from planner.planning.optimal import problem as optimal_problem


def _local_hessian(
    inputs: list[ca.SX], variables: int, lagrangian: ca.SX, lams: list[ca.SX]
) -> tuple[ca.Function, ca.Sparsity]:
    """``h(inputs..., lams...) -> nonzeros`` of the upper triangle of the Hessian of
    ``lagrangian`` in the first ``variables`` entries of ``vertcat(inputs)``."""
    z = ca.vertcat(*inputs)
    hess, _ = ca.hessian(lagrangian, z[:variables])
    upper = ca.triu(hess)
    nonzeros = ca.vertcat(*upper.nonzeros())
    return ca.Function("h", [*inputs, *lams], [nonzeros]), upper.sparsity()


def _scatter(
    sparsity: ca.Sparsity,
    maps: list[list[int]],
    offset: int,
    rows: list[int],
    cols: list[int],
    vals: list[tuple[float, int]],
) -> None:
    """Append ``(global row, global col)`` and ``(weight, local non-zero)`` of local blocks.

    ``maps[i][a]`` is the global index of local variable ``a`` of instance ``i``;
    local non-zero ``j`` of instance ``i`` is at ``offset + i * nnz + j``.
    """
    r, c = sparsity.get_triplet()
    nnz = sparsity.nnz()
    for i, index in enumerate(maps):
        for j, (a, b) in enumerate(zip(r, c, strict=True)):
            ga, gb = index[a], index[b]
            if ga > gb:
                ga, gb = gb, ga
            weight = 2.0 if (a != b and ga == gb) else 1.0
            rows.append(ga)
            cols.append(gb)
            vals.append((weight, offset + i * nnz + j))


def structured_nlp(
    params: RobotParams, mode: tuple[int, ...], limits: Limits, n: int
) -> tuple[dict[str, Any], ca.Function]:
    """The planner's NLP on ``n`` intervals and its assembled exact ``hess_lag``."""
    structure = optimal_problem.Structure.of(limits)
    nlp, shapes = optimal_problem._nlp(params, mode, structure, n, False)
    node = optimal_problem._node_function(params, mode, structure)  # type: ignore[arg-type]
    velocity = optimal_problem._velocity_function(params, mode, structure)  # type: ignore[arg-type]
    speeds = structure.platform_speed or structure.platform_angular_speed
    interior = optimal_problem._interior_rows(bool(speeds))
    w, p = nlp["x"], nlp["p"]
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", nlp["g"].size1())
    # Where each block's multipliers start in lam_g.
    starts = np.concatenate([[0], np.cumsum([r * c for r, c in shapes])]).astype(int)
    # Node terms: the node function's non-empty outputs are blocks 1.. in order.
    x, u_in, u_out = ca.SX.sym("x", 12), ca.SX.sym("u_in", 6), ca.SX.sym("u_out", 6)
    f, r0 = ca.SX.sym("f", 12), ca.SX.sym("r0", 9)
    outs = node(x, u_in, u_out, f, r0)
    node_outs = [o for o in outs if o.numel() > 0]
    node_lams = [ca.SX.sym(f"l{i}", o.numel()) for i, o in enumerate(node_outs)]
    lag = sum(ca.dot(lam, out) for lam, out in zip(node_lams, node_outs, strict=True))
    h_node, sp_node = _local_hessian([x, u_in, u_out, f, r0], 36, lag, node_lams)
    # Interval terms: integration, and the interior rows.
    big_t, x1, u = ca.SX.sym("T"), ca.SX.sym("x1", 12), ca.SX.sym("u", 6)
    h = big_t / n
    integ = ca.vertcat(
        x1[0:6] - (x[0:6] + h * x[6:12] + 0.5 * h**2 * u), x1[6:12] - (x[6:12] + h * u)
    )
    int_lams = [ca.SX.sym("li", 12)]
    lag_i = ca.dot(int_lams[0], integ)
    for k, (frac, motors, speed) in enumerate(interior):
        tau = frac * h
        inner = ca.vertcat(x[0:6] + tau * x[6:12] + 0.5 * tau**2 * u, x[6:12] + tau * u)
        mv, sp = velocity(inner, r0)
        if motors:
            int_lams.append(ca.SX.sym(f"lm{k}", 6))
            lag_i += ca.dot(int_lams[-1], mv)
        if speed:
            int_lams.append(ca.SX.sym(f"ls{k}", sp.numel()))
            lag_i += ca.dot(int_lams[-1], sp)
    h_int, sp_int = _local_hessian([big_t, x, x1, u, r0], 31, lag_i, int_lams)
    # Global indices of the local variables.
    ix = lambda k: list(range(1 + 12 * k, 13 + 12 * k))  # noqa: E731
    iu = lambda k: list(range(1 + 12 * (n + 1) + 6 * k, 7 + 12 * (n + 1) + 6 * k))  # noqa: E731
    i_f = lambda k: list(range(1 + 18 * n + 12 + 12 * k, 13 + 18 * n + 12 + 12 * k))  # noqa: E731
    node_maps = [ix(k) + iu(max(k - 1, 0)) + iu(min(k, n - 1)) + i_f(k) for k in range(n + 1)]
    int_maps = [[0, *ix(k), *ix(k + 1), *iu(k)] for k in range(n)]
    rows: list[int] = []
    cols: list[int] = []
    vals: list[tuple[float, int]] = []
    _scatter(sp_node, node_maps, 0, rows, cols, vals)
    _scatter(sp_int, int_maps, sp_node.nnz() * (n + 1), rows, cols, vals)
    # The multipliers of each local term, mapped (columns: nodes or intervals).
    r0_all = ca.repmat(p[0:9], 1, n + 1)
    xs = ca.reshape(w[1 : 1 + 12 * (n + 1)], 12, n + 1)
    us = ca.reshape(w[1 + 12 * (n + 1) : 1 + 18 * n + 12], 6, n)
    fs = ca.reshape(w[1 + 18 * n + 12 :], 12, n + 1)
    node_lam_mx = [
        ca.reshape(lam_g[starts[b] : starts[b + 1]], shapes[b][0], shapes[b][1])
        for b in range(1, 1 + len(node_outs))
    ]
    int_lam_mx = [ca.reshape(lam_g[starts[0] : starts[1]], 12, n)] + [
        ca.reshape(lam_g[starts[b] : starts[b + 1]], shapes[b][0], shapes[b][1])
        for b in range(1 + len(node_outs), len(shapes))
    ]
    u_ins = ca.horzcat(us[:, 0], us)
    u_outs = ca.horzcat(us, us[:, n - 1])
    local_node = h_node.map(n + 1)(xs, u_ins, u_outs, fs, r0_all, *node_lam_mx)
    local_int = h_int.map(n)(
        ca.repmat(w[0], 1, n), xs[:, :-1], xs[:, 1:], us, r0_all[:, :n], *int_lam_mx
    )
    local = ca.vertcat(ca.vec(local_node), ca.vec(local_int))
    size = int(w.size1())
    # Sum the local non-zeros into the global upper triangle (column-major order).
    pairs = sorted(set(zip(rows, cols, strict=True)), key=lambda rc: (rc[1], rc[0]))
    position = {rc: i for i, rc in enumerate(pairs)}
    scatter = sparse.coo_matrix(
        (
            [v[0] for v in vals],
            ([position[rc] for rc in zip(rows, cols, strict=True)], [v[1] for v in vals]),
        ),
        shape=(len(pairs), int(local.size1())),
    ).tocsc()
    sp_glob = ca.Sparsity.triplet(size, size, [r for r, _ in pairs], [c for _, c in pairs])
    dm = ca.DM(
        ca.Sparsity(scatter.shape[0], scatter.shape[1], scatter.indptr.tolist(),
                    scatter.indices.tolist()),
        scatter.data,
    )  # fmt: skip
    hess = ca.MX(sp_glob, ca.mtimes(dm, local))
    cost_hess, _ = ca.hessian(lam_f * nlp["f"], w)
    total = ca.triu(hess + ca.triu(cost_hess))
    hess_lag = ca.Function(
        "nlp_hess_l",
        [w, p, lam_f, lam_g],
        [total],
        ["x", "p", "lam_f", "lam_g"],
        ["triu_hess_gamma_x_x"],
    )
    return nlp, hess_lag


def compiled_structured(
    params: RobotParams, mode: tuple[int, ...], limits: Limits, n: int
) -> tuple[str, list[tuple[int, int]]]:
    """The path of the compiled library with the assembled Hessian (compiled on a miss),
    and the problem's block shapes."""
    structure = optimal_problem.Structure.of(limits)
    source = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:16]
    key = repr((params, mode, structure, n, "structured hessian", source))
    lib = compiled.library_path(key, "exact")
    nlp, hess_lag = structured_nlp(params, mode, limits, n)
    _, shapes = optimal_problem._nlp(params, mode, structure, n, False)
    if lib.exists():
        return str(lib), shapes
    _check_against_casadi(nlp, hess_lag)
    lib.parent.mkdir(parents=True, exist_ok=True)
    options = {"expand": False, "ipopt": {"hessian_approximation": "exact"}}
    builder = ca.nlpsol(lib.stem, "ipopt", nlp, options)
    with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
        cwd = os.getcwd()
        try:
            os.chdir(tmp)
            # The library nlpsol loads: CasADi's functions but for its Hessian
            # (generate_dependencies leaves out a hess_lag passed as an option).
            generator = ca.CodeGenerator(f"{lib.stem}.c")
            generator.add(builder.oracle())
            for name in ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_grad", "nlp_jac_g"):
                generator.add(builder.get_function(name))
            generator.add(hess_lag)
            generator.generate()
        finally:
            os.chdir(cwd)
        out = Path(tmp) / lib.name
        cc = compiled._compiler() or "cc"
        command = compiled._compile_command(cc, Path(tmp) / f"{lib.stem}.c", out)
        subprocess.run(command, check=True, capture_output=True)
        os.replace(out, lib)
    return str(lib), shapes


def _check_against_casadi(nlp: dict[str, Any], hess_lag: ca.Function) -> None:
    """Raise unless ``hess_lag`` equals CasADi's own Hessian of ``nlp`` (sparsity and
    values to 1e-10 of the largest) at a seeded random point with random multipliers."""
    options = {"ipopt": {"hessian_approximation": "exact"}, "print_time": False}
    reference = ca.nlpsol("reference", "ipopt", nlp, options).get_function("nlp_hess_l")
    rng = np.random.default_rng(3)
    size = nlp["x"].size1()
    n = (size - 13) // 30  # 1 + 12 (n + 1) + 6 n + 12 (n + 1) variables
    # Nodes near the work volume's centre, moving: the robot's functions are defined.
    x = np.zeros((12, n + 1))
    x[2] = 0.14
    x += rng.uniform(-0.02, 0.02, x.shape)
    w = np.concatenate([[0.25], x.T.ravel(), rng.uniform(-1.0, 1.0, 6 * n + 12 * (n + 1))])
    p = np.concatenate([np.eye(3).ravel(), [0.25]])
    lam = rng.standard_normal(nlp["g"].size1())
    theirs = reference(w, p, 0.7, lam)
    mine = hess_lag(w, p, 0.7, lam)
    if mine.sparsity() != theirs.sparsity():
        raise RuntimeError("the assembled Hessian's sparsity is not CasADi's")
    error = float(np.abs((mine - theirs).full()).max())
    scale = float(np.abs(theirs.full()).max())
    if not np.isfinite(scale) or not error <= 1e-10 * scale:
        raise RuntimeError(f"the assembled Hessian is off CasADi's by {error:.3g} of {scale:.3g}")
