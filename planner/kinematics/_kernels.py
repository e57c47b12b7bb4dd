"""Compiled per-sample kernels of the inverse kinematics, margins and Jacobian.

These loops are the arithmetic of eqs. (1)-(6) of the paper (and their
counterpart for the spherical-at-motor joint order) written once, compiled by
numba, and called by the thin wrappers in :mod:`planner.kinematics.inverse`
and :mod:`planner.kinematics.jacobian` (:mod:`planner.kinematics.margins` names
the margin rows). Inputs are validated there; nothing here raises.

Three kernels share the per-link arithmetic, so they agree to the last bit:

* :func:`motor_positions`: motor centres only (``check=False``);
* :func:`check`: motor centres and whether every constraint holds (the checked
  public call), without computing a margin where its sign is already known;
* :func:`solve`: everything, every margin's value included.

The arithmetic avoids inverse trigonometric functions wherever a ratio does:

* Revolute at motor: ``l cos(beta_i) = +-sqrt((l - p_iz)(l + p_iz))``, which is
  NaN exactly where the height is unreachable (``|p_iz| > l``), and
  ``sin(beta_i) = p_iz / l``; ``asin`` is evaluated only where the elevation is
  returned.
* Spherical at motor: ``psi = phi + m h`` with ``cos(phi), sin(phi) = (a, b) / rho``
  and ``cos(h) = c``, ``sin(h) = sqrt((1 - c)(1 + c))``, so ``cos(psi)`` and
  ``sin(psi)`` follow from the sum formulas; ``atan2`` only where ``psi`` is
  returned or checked.
* :func:`check` compares an angle limit in the sine (elevation) or cosine
  (cone) of the angle, against bounds computed once per call. Within
  :data:`FILTER` of a bound it computes the margin exactly as :func:`solve`
  does and tests its sign, so both kernels decide every pose identically.
  It computes the distance of two links only where their bounding boxes lie
  closer than the clearance (plus :data:`FILTER`) along x or y.

No ``fastmath``: without it LLVM keeps IEEE semantics (no reassociation, no
fused multiply-add), which is what makes the three kernels bitwise consistent.

Geometry arrays (all float64):

* ``joints_k`` (3, 3): platform joints in K, m.
* ``axes`` (3, 3): revolute axes; in N (revolute at motor) or K (spherical at motor).
* ``sockets`` (3, 3): spherical joints' socket axes; in K (revolute at motor,
  pointing toward the motor) or N (spherical at motor, pointing toward the platform).
* ``yaw`` (3, 2): unit horizontal link-plane directions (revolute at motor only).
* ``scalars`` (N_SCALARS,): the packed scalar parameters, layout ``S_*``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

REVOLUTE_AT_MOTOR = 0
SPHERICAL_AT_MOTOR = 1

# Row indices of the margin array, in the order of planner.errors.Constraint.
M_HEIGHT = 0
M_TABLE = 1
M_OVERLAP = 2
M_ELEVATION = 3
M_CONE = 4
M_PLATFORM_REVOLUTE = 5
M_INTERFERENCE = 6
N_MARGINS = 7

PAIRS = ((0, 1), (0, 2), (1, 2))

# Layout of the packed scalar parameters.
S_LINK_LENGTH = 0
S_LINK_RADIUS = 1
S_CLEARANCE = 2
S_CONE = 3
S_TABLE_HALF = 4  # 4, 5
S_FOOTPRINT = 6  # 6, 7
S_ELEVATION = 8  # 8, 9
S_PLATFORM = 10  # 10, 11
N_SCALARS = 12

FILTER = 1e-9
"""Half-width of the band around a sine or cosine bound inside which :func:`check`
computes the margin itself (dimensionless; rounding differences are ~1e-16)."""

_SPHERICAL_RHO_MIN = 1e-12  # below it the link plane is parallel to the table

_HALF_PI = 0.5 * math.pi
_NAN = math.nan


# Per-link arithmetic --------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _joint(pos, rot, joints_k, k, i):
    """Platform joint ``i`` of pose ``k`` in N, eq. (3): ``p_i = q + R p_i^K`` (m)."""
    jx = joints_k[i, 0]
    jy = joints_k[i, 1]
    jz = joints_k[i, 2]
    px = pos[k, 0] + rot[k, 0, 0] * jx + rot[k, 0, 1] * jy + rot[k, 0, 2] * jz
    py = pos[k, 1] + rot[k, 1, 0] * jx + rot[k, 1, 1] * jy + rot[k, 1, 2] * jz
    pz = pos[k, 2] + rot[k, 2, 0] * jx + rot[k, 2, 1] * jy + rot[k, 2, 2] * jz
    return px, py, pz


@njit(cache=True, error_model="numpy")
def _revolute_reach(pz, ell, mode):
    """``l cos(beta)`` of the branch ``mode`` (m, signed); NaN where ``|pz| > l``."""
    return mode * math.sqrt((ell - pz) * (ell + pz))


@njit(cache=True, error_model="numpy")
def _revolute_direction(reach, pz, inv_ell, yx, yy):
    """Unit link direction, motor -> platform joint, from ``l cos(beta)`` and ``p_z``."""
    cb = reach * inv_ell
    return cb * yx, cb * yy, min(1.0, max(-1.0, pz * inv_ell))


@njit(cache=True, error_model="numpy")
def _spherical_link(rot, joints_k, inv_norm_e, k, i, pz, ell, mode):
    """Link of the spherical-at-motor order in the plane of ``e_i`` and ``n``.

    Returns
    -------
    height : float
        Height margin ``l rho - |p_z|`` (m).
    sx, sy, sz : float
        Unit link direction, motor -> platform (NaN where the height is unreachable).
    cp, sp : float
        ``cos(psi)``, ``sin(psi)``: direction joint -> motor is ``cos(psi) e - sin(psi) n``.
    c : float
        ``cos(h)``, the half-angle of the two branches about ``phi``.
    """
    jx = joints_k[i, 0]
    jy = joints_k[i, 1]
    ex = (rot[k, 0, 0] * jx + rot[k, 0, 1] * jy) * inv_norm_e[i]
    ey = (rot[k, 1, 0] * jx + rot[k, 1, 1] * jy) * inv_norm_e[i]
    ez = (rot[k, 2, 0] * jx + rot[k, 2, 1] * jy) * inv_norm_e[i]
    nx = rot[k, 0, 2]
    ny = rot[k, 1, 2]
    nz = rot[k, 2, 2]
    # Motor height p_z + l u_z = 0 with u = cos(psi) e - sin(psi) n:
    # a cos(psi) + b sin(psi) = -p_z / l, a = e_z, b = -n_z.
    a = ez
    b = -nz
    rho = math.sqrt(a * a + b * b)
    height = ell * rho - abs(pz)
    if not (rho >= _SPHERICAL_RHO_MIN and height >= 0.0):
        return height, _NAN, _NAN, _NAN, _NAN, _NAN, _NAN
    c = min(1.0, max(-1.0, -pz / (ell * rho)))
    sh = mode * math.sqrt((1.0 - c) * (1.0 + c))
    ca = a / rho
    sa = b / rho
    cp = ca * c - sa * sh
    sp = sa * c + ca * sh
    return height, sp * nx - cp * ex, sp * ny - cp * ey, sp * nz - cp * ez, cp, sp, c


@njit(cache=True, error_model="numpy")
def _revolute_socket_dot(rot, sockets, k, i, sx, sy, sz):
    """Cosine between the link (toward the motor) and the socket axis ``R a_i^K``."""
    ax = rot[k, 0, 0] * sockets[i, 0] + rot[k, 0, 1] * sockets[i, 1] + rot[k, 0, 2] * sockets[i, 2]
    ay = rot[k, 1, 0] * sockets[i, 0] + rot[k, 1, 1] * sockets[i, 1] + rot[k, 1, 2] * sockets[i, 2]
    az = rot[k, 2, 0] * sockets[i, 0] + rot[k, 2, 1] * sockets[i, 1] + rot[k, 2, 2] * sockets[i, 2]
    return -(sx * ax + sy * ay + sz * az)


@njit(cache=True, error_model="numpy")
def _spherical_socket_dot(sockets, i, sx, sy, sz):
    """Cosine between the link (toward the platform) and the socket axis in N."""
    return sx * sockets[i, 0] + sy * sockets[i, 1] + sz * sockets[i, 2]


# Margins (negative: violated) ------------------------------------------------


@njit(cache=True, error_model="numpy")
def _revolute_elevation(sin_beta, mode):
    """Elevation ``beta`` of the branch ``mode`` and its angle to the branch merge (rad)."""
    a = math.asin(sin_beta)
    beta = a if mode > 0 else math.pi - a
    return beta, _HALF_PI - abs(a)


@njit(cache=True, error_model="numpy")
def _interval_margin(value, lo, hi):
    return min(value - lo, hi - value)


@njit(cache=True, error_model="numpy")
def _cone_margin(dot, half_angle):
    return half_angle - math.acos(min(1.0, max(-1.0, dot)))


@njit(cache=True, error_model="numpy")
def _table_margin(bx, by, reach_x, reach_y):
    return min(reach_x - abs(bx), reach_y - abs(by))


@njit(cache=True, error_model="numpy")
def _overlap_margin(bix, biy, bjx, bjy, fx, fy):
    return max(abs(bix - bjx) - fx, abs(biy - bjy) - fy)


@njit(cache=True, error_model="numpy")
def _link_distance2(bix, biy, pix, piy, piz, bjx, bjy, pjx, pjy, pjz, ell2, inv_ell2):
    """Squared smallest distance between links ``i`` and ``j`` (m^2).

    Each link is the segment from its motor centre (``z = 0``) to its platform
    joint, of length ``l`` (``ell2 = l^2``): Ericson, *Real-Time Collision
    Detection* 5.1.9, with both squared lengths known.
    """
    dix = pix - bix
    diy = piy - biy
    djx = pjx - bjx
    djy = pjy - bjy
    rx = bix - bjx
    ry = biy - bjy
    f = djx * rx + djy * ry
    c = dix * rx + diy * ry
    b = dix * djx + diy * djy + piz * pjz
    denom = ell2 * ell2 - b * b
    s = min(1.0, max(0.0, (b * f - c * ell2) / denom)) if denom > 1e-18 else 0.0
    t = (b * s + f) * inv_ell2
    if t < 0.0:
        t = 0.0
        s = min(1.0, max(0.0, -c * inv_ell2))
    elif t > 1.0:
        t = 1.0
        s = min(1.0, max(0.0, (b - c) * inv_ell2))
    dx = rx + dix * s - djx * t
    dy = ry + diy * s - djy * t
    dz = piz * s - pjz * t
    return dx * dx + dy * dy + dz * dz


@njit(cache=True, error_model="numpy")
def _link_distance2_of(motors, joints, k, i, j, ell2, inv_ell2):
    return _link_distance2(
        motors[k, i, 0], motors[k, i, 1], joints[i, 0], joints[i, 1], joints[i, 2],
        motors[k, j, 0], motors[k, j, 1], joints[j, 0], joints[j, 1], joints[j, 2],
        ell2, inv_ell2,
    )  # fmt: skip


@njit(cache=True, error_model="numpy")
def _box_gap(motors, joints, k, i, j):
    """A lower bound of the distance between links ``i`` and ``j`` (m).

    How far apart their bounding boxes lie along x or y (negative when both
    overlap). Each link's box spans its motor centre and its platform joint; every point of
    one box is at least this far from every point of the other. Not meaningful
    where a motor centre is NaN (the height check has failed that pose already).
    """
    gap = -math.inf
    for c in range(2):
        bi, pi_ = motors[k, i, c], joints[i, c]
        bj, pj = motors[k, j, c], joints[j, c]
        gap = max(gap, min(bj, pj) - max(bi, pi_), min(bi, pi_) - max(bj, pj))
    return gap


@njit(cache=True, error_model="numpy")
def _interference_margin(dist2, two_radii, clearance):
    return math.sqrt(dist2) - two_radii - clearance


# Constants of one call ---------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _sine_bounds(lo, hi, flipped):
    """Bounds on ``sin(beta)`` equivalent to ``lo <= beta <= hi``.

    ``beta = asin(s)`` (in [-pi/2, pi/2], increasing in ``s``), or with
    ``flipped`` ``beta = pi - asin(s)`` (in [pi/2, 3 pi/2], decreasing).
    Returns ``(s_lo, s_hi)``, infinite where a limit cannot bind.
    """
    if not flipped:
        s_lo = -np.inf if lo < -_HALF_PI else (math.sin(lo) if lo <= _HALF_PI else np.inf)
        s_hi = np.inf if hi > _HALF_PI else (math.sin(hi) if hi >= -_HALF_PI else -np.inf)
    else:
        s_hi = np.inf if lo < _HALF_PI else (math.sin(lo) if lo <= 3 * _HALF_PI else -np.inf)
        s_lo = -np.inf if hi > 3 * _HALF_PI else (math.sin(hi) if hi >= _HALF_PI else np.inf)
    return s_lo, s_hi


@njit(cache=True, error_model="numpy")
def _length_constants(scalars):
    """Length constants of one call, m (from the ``S_*`` layout).

    ``l``, ``1/l``, ``l^2``, ``1/l^2``, the motors' reach on the table in x and
    y (half table minus half footprint), and the footprint in x and y.
    """
    ell = scalars[S_LINK_LENGTH]
    return (
        ell,
        1.0 / ell,
        ell * ell,
        1.0 / (ell * ell),
        scalars[S_TABLE_HALF] - 0.5 * scalars[S_FOOTPRINT],
        scalars[S_TABLE_HALF + 1] - 0.5 * scalars[S_FOOTPRINT + 1],
        scalars[S_FOOTPRINT],
        scalars[S_FOOTPRINT + 1],
    )


@njit(cache=True, error_model="numpy")
def _limit_constants(scalars):
    """Limit constants of one call (from the ``S_*`` layout).

    Elevation limits, cone half-angle and platform revolute limits (rad); twice
    the link radius and the clearance (m).
    """
    return (
        scalars[S_ELEVATION],
        scalars[S_ELEVATION + 1],
        scalars[S_CONE],
        scalars[S_PLATFORM],
        scalars[S_PLATFORM + 1],
        2.0 * scalars[S_LINK_RADIUS],
        scalars[S_CLEARANCE],
    )


@njit(cache=True, error_model="numpy")
def _inverse_norms(joints_k):
    out = np.empty(3)
    for i in range(3):
        out[i] = 1.0 / math.sqrt(joints_k[i, 0] ** 2 + joints_k[i, 1] ** 2)
    return out


# Kernels ----------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def motor_positions(pos, rot, joints_k, yaw, variant, modes, link_length, motors):
    """Motor centres for a batch of poses, eqs. (1)-(6); no constraint checked.

    Parameters
    ----------
    pos : (N, 3) float, m
    rot : (N, 3, 3) float
    joints_k : (3, 3) float, m
    yaw : (3, 2) float, unit link-plane directions (revolute at motor)
    variant : int, REVOLUTE_AT_MOTOR or SPHERICAL_AT_MOTOR
    modes : (3,) int, +1 or -1 per link (IK branch)
    link_length : float, m
    motors : (N, 3, 2) out, motor centres, m (NaN where the height is unreachable)
    """
    n = pos.shape[0]
    ell = link_length
    inv_norm_e = _inverse_norms(joints_k)
    for k in range(n):
        for i in range(3):
            px, py, pz = _joint(pos, rot, joints_k, k, i)
            if variant == REVOLUTE_AT_MOTOR:
                reach = _revolute_reach(pz, ell, modes[i])
                motors[k, i, 0] = px - reach * yaw[i, 0]
                motors[k, i, 1] = py - reach * yaw[i, 1]
            else:
                _, sx, sy, _, _, _, _ = _spherical_link(
                    rot, joints_k, inv_norm_e, k, i, pz, ell, modes[i]
                )
                motors[k, i, 0] = px - ell * sx
                motors[k, i, 1] = py - ell * sy


@njit(cache=True, error_model="numpy")
def check(pos, rot, joints_k, yaw, sockets, scalars, variant, modes, motors, ok):
    """Motor centres and whether each pose satisfies every work-volume constraint.

    Decides exactly as :func:`solve` (``ok`` there), computing a margin only
    within :data:`FILTER` of its bound.

    Parameters
    ----------
    pos, rot, joints_k, yaw, sockets, scalars, variant, modes
        As :func:`solve`.
    motors : (N, 3, 2) out, m (NaN where the height is unreachable)
    ok : (N,) bool out

    Returns
    -------
    int
        Number of poses with ``ok`` False.
    """
    n = pos.shape[0]
    ell, inv_ell, ell2, inv_ell2, reach_x, reach_y, fx, fy = _length_constants(scalars)
    lo, hi, cone, p_lo, p_hi, two_radii, clearance = _limit_constants(scalars)
    cos_cone_pass = math.cos(cone) + FILTER
    dist_pass = two_radii + clearance + FILTER
    dist2_pass = dist_pass**2
    inv_norm_e = _inverse_norms(joints_k)
    # Sine-of-elevation band in which the elevation limit surely holds, per link.
    s_pass = np.empty((3, 2))
    for i in range(3):
        s_lo, s_hi = _sine_bounds(lo, hi, variant == REVOLUTE_AT_MOTOR and modes[i] < 0)
        s_pass[i, 0] = s_lo + FILTER
        s_pass[i, 1] = s_hi - FILTER
    joints = np.empty((3, 3))
    bad = 0
    for k in range(n):
        good = True
        for i in range(3):
            px, py, pz = _joint(pos, rot, joints_k, k, i)
            joints[i, 0] = px
            joints[i, 1] = py
            joints[i, 2] = pz
            if variant == REVOLUTE_AT_MOTOR:
                reach = _revolute_reach(pz, ell, modes[i])
                bx = px - reach * yaw[i, 0]
                by = py - reach * yaw[i, 1]
                good &= ell - abs(pz) >= 0.0
                sx, sy, sz = _revolute_direction(reach, pz, inv_ell, yaw[i, 0], yaw[i, 1])
                dot = _revolute_socket_dot(rot, sockets, k, i, sx, sy, sz)
                if not (s_pass[i, 0] <= sz <= s_pass[i, 1]):
                    beta, _ = _revolute_elevation(sz, modes[i])
                    good &= _interval_margin(beta, lo, hi) >= 0.0
            else:
                height, sx, sy, sz, cp, sp, _ = _spherical_link(
                    rot, joints_k, inv_norm_e, k, i, pz, ell, modes[i]
                )
                bx = px - ell * sx
                by = py - ell * sy
                good &= height >= 0.0
                dot = _spherical_socket_dot(sockets, i, sx, sy, sz)
                if not (s_pass[i, 0] <= sz <= s_pass[i, 1]):
                    beta = math.asin(min(1.0, max(-1.0, sz)))
                    good &= _interval_margin(beta, lo, hi) >= 0.0
                good &= _interval_margin(math.atan2(sp, cp), p_lo, p_hi) >= 0.0
            motors[k, i, 0] = bx
            motors[k, i, 1] = by
            good &= _table_margin(bx, by, reach_x, reach_y) >= 0.0
            if not dot >= cos_cone_pass:
                good &= _cone_margin(dot, cone) >= 0.0
        for m in range(3):
            i, j = PAIRS[m]
            good &= (
                _overlap_margin(
                    motors[k, i, 0], motors[k, i, 1], motors[k, j, 0], motors[k, j, 1], fx, fy
                )
                >= 0.0
            )
            if _box_gap(motors, joints, k, i, j) >= dist_pass:
                continue  # the links' boxes are farther apart than the clearance
            dist2 = _link_distance2_of(motors, joints, k, i, j, ell2, inv_ell2)
            if not dist2 >= dist2_pass:
                good &= _interference_margin(dist2, two_radii, clearance) >= 0.0
        ok[k] = good
        bad += not good
    return bad


@njit(cache=True, error_model="numpy")
def solve(
    pos,
    rot,
    joints_k,
    yaw,
    sockets,
    scalars,
    variant,
    modes,
    motors,
    link_dir,
    joints_n,
    elevations,
    branch,
    psi,
    margins,
    ok,
):
    """Inverse kinematics, link geometry and every constraint margin of a batch.

    Parameters
    ----------
    pos : (N, 3) float, m
    rot : (N, 3, 3) float
    joints_k : (3, 3) float, m
    yaw : (3, 2) float, unit link-plane directions (revolute at motor)
    sockets : (3, 3) float, unit socket axes (K or N, see module doc)
    scalars : (N_SCALARS,) float, layout ``S_*``, m and rad
    variant : int, REVOLUTE_AT_MOTOR or SPHERICAL_AT_MOTOR
    modes : (3,) int, +1 or -1 per link (IK branch)
    motors : (N, 3, 2) out, motor centres, m
    link_dir : (N, 3, 3) out, unit link direction from motor to platform joint
    joints_n : (N, 3, 3) out, platform joints in N, m
    elevations : (N, 3) out, rad; revolute at motor: the revolute joint angle
        from the link-yaw direction toward +z; spherical at motor: the angle of
        the link above the table
    branch : (N, 3) out, angle to the nearest IK branch merge, rad
    psi : (N, 3) out, platform revolute angles (spherical at motor; NaN
        otherwise), rad
    margins : (N, 7, 3) out; rows in the order of ``Constraint``; per link for
        per-link constraints, per pair ``PAIRS`` for overlap and interference.
        NaN where a link's geometry is undefined (height unreachable), except
        its height margin.
    ok : (N,) bool out, every margin non-negative and defined

    Outputs of a link whose height is unreachable are NaN.
    """
    n = pos.shape[0]
    ell, inv_ell, ell2, inv_ell2, reach_x, reach_y, fx, fy = _length_constants(scalars)
    lo, hi, cone, p_lo, p_hi, two_radii, clearance = _limit_constants(scalars)
    inv_norm_e = _inverse_norms(joints_k)
    for k in range(n):
        for i in range(3):
            px, py, pz = _joint(pos, rot, joints_k, k, i)
            joints_n[k, i, 0] = px
            joints_n[k, i, 1] = py
            joints_n[k, i, 2] = pz
            if variant == REVOLUTE_AT_MOTOR:
                reach = _revolute_reach(pz, ell, modes[i])
                bx = px - reach * yaw[i, 0]
                by = py - reach * yaw[i, 1]
                margins[k, M_HEIGHT, i] = ell - abs(pz)
                defined = ell - abs(pz) >= 0.0
                sx, sy, sz = _revolute_direction(reach, pz, inv_ell, yaw[i, 0], yaw[i, 1])
                dot = _revolute_socket_dot(rot, sockets, k, i, sx, sy, sz)
                beta, to_merge = _revolute_elevation(sz, modes[i])
                psi[k, i] = _NAN
                margins[k, M_PLATFORM_REVOLUTE, i] = np.inf
            else:
                height, sx, sy, sz, cp, sp, c = _spherical_link(
                    rot, joints_k, inv_norm_e, k, i, pz, ell, modes[i]
                )
                bx = px - ell * sx
                by = py - ell * sy
                margins[k, M_HEIGHT, i] = height
                defined = sx == sx
                dot = _spherical_socket_dot(sockets, i, sx, sy, sz)
                beta = math.asin(min(1.0, max(-1.0, sz)))
                to_merge = _HALF_PI - abs(math.asin(c))
                angle = math.atan2(sp, cp)
                psi[k, i] = angle
                margins[k, M_PLATFORM_REVOLUTE, i] = _interval_margin(angle, p_lo, p_hi)
            if not defined:
                bx = by = sx = sy = sz = beta = to_merge = _NAN
                psi[k, i] = _NAN
                margins[k, M_TABLE, i] = _NAN
                margins[k, M_ELEVATION, i] = _NAN
                margins[k, M_CONE, i] = _NAN
                if variant == SPHERICAL_AT_MOTOR:
                    margins[k, M_PLATFORM_REVOLUTE, i] = _NAN
            else:
                margins[k, M_TABLE, i] = _table_margin(bx, by, reach_x, reach_y)
                margins[k, M_ELEVATION, i] = _interval_margin(beta, lo, hi)
                margins[k, M_CONE, i] = _cone_margin(dot, cone)
            motors[k, i, 0] = bx
            motors[k, i, 1] = by
            link_dir[k, i, 0] = sx
            link_dir[k, i, 1] = sy
            link_dir[k, i, 2] = sz
            elevations[k, i] = beta
            branch[k, i] = to_merge
        for m in range(3):
            i, j = PAIRS[m]
            if motors[k, i, 0] != motors[k, i, 0] or motors[k, j, 0] != motors[k, j, 0]:
                margins[k, M_OVERLAP, m] = _NAN
                margins[k, M_INTERFERENCE, m] = _NAN
            else:
                margins[k, M_OVERLAP, m] = _overlap_margin(
                    motors[k, i, 0], motors[k, i, 1], motors[k, j, 0], motors[k, j, 1], fx, fy
                )
                dist2 = _link_distance2_of(motors, joints_n[k], k, i, j, ell2, inv_ell2)
                margins[k, M_INTERFERENCE, m] = _interference_margin(dist2, two_radii, clearance)
        good = True
        for r in range(N_MARGINS):
            for c in range(3):
                if not margins[k, r, c] >= 0.0:  # also catches NaN
                    good = False
        ok[k] = good


@njit(cache=True, error_model="numpy")  # inf or NaN at an inverse singularity
def jacobian(rot, joints_k, link_dir, axes, variant, link_length, jac, wrench, detq):
    """Motor-velocity Jacobian ``b_dot = J @ (v, omega)`` and the constraint lines.

    Per link, with link direction ``s`` (motor -> platform), revolute axis ``t``
    (fixed in N, or fixed in K and rotating with it) and lever arm ``r = R p_i``:

    * the fixed length gives ``s . b_dot = s . v + (r x s) . omega``;
    * the revolute plane gives ``t . b_dot = t . v + (r x t [+ t x l s]) . omega``,
      the bracket only where ``t`` turns with the platform.

    The motor velocity has no z part, so ``b_dot = Q^-1 W xi`` with ``Q`` the 2x2
    horizontal parts of ``s`` and ``t``.

    Parameters
    ----------
    rot : (N, 3, 3) float
    joints_k : (3, 3) float, m
    link_dir : (N, 3, 3) float
    axes : (3, 3) float, revolute axes (N or K)
    variant : int
    link_length : float, m
    jac : (N, 6, 6) out, rows (b0x, b0y, b1x, b1y, b2x, b2y), columns (v, omega)
    wrench : (N, 6, 6) out, the constraint lines W (rows as above, per link s then t)
    detq : (N, 3) out, det Q per link (dimensionless; 0 at an inverse singularity)
    """
    n = rot.shape[0]
    # Scalars throughout (no small arrays: an allocation per link made the
    # kernel ten times slower); the same operations in the same order.
    for k in range(n):
        for i in range(3):
            r0, r1, r2 = _rotated(rot, k, joints_k, i)
            s0, s1, s2 = link_dir[k, i, 0], link_dir[k, i, 1], link_dir[k, i, 2]
            if variant == REVOLUTE_AT_MOTOR:
                t0, t1, t2 = axes[i, 0], axes[i, 1], axes[i, 2]
            else:
                t0, t1, t2 = _rotated(rot, k, axes, i)
            rs0, rs1, rs2 = _cross(r0, r1, r2, s0, s1, s2)
            rt0, rt1, rt2 = _cross(r0, r1, r2, t0, t1, t2)
            if variant == SPHERICAL_AT_MOTOR:
                ts0, ts1, ts2 = _cross(t0, t1, t2, s0, s1, s2)
                rt0 = rt0 + link_length * ts0
                rt1 = rt1 + link_length * ts1
                rt2 = rt2 + link_length * ts2
            row_s = 2 * i
            row_t = 2 * i + 1
            wrench[k, row_s, 0], wrench[k, row_s, 1], wrench[k, row_s, 2] = s0, s1, s2
            wrench[k, row_s, 3], wrench[k, row_s, 4], wrench[k, row_s, 5] = rs0, rs1, rs2
            wrench[k, row_t, 0], wrench[k, row_t, 1], wrench[k, row_t, 2] = t0, t1, t2
            wrench[k, row_t, 3], wrench[k, row_t, 4], wrench[k, row_t, 5] = rt0, rt1, rt2
            det = s0 * t1 - s1 * t0  # det Q, Q = [[s0, s1], [t0, t1]]
            detq[k, i] = det
            for c in range(6):
                ws = wrench[k, row_s, c]
                wt = wrench[k, row_t, c]
                jac[k, row_s, c] = (t1 * ws - s1 * wt) / det
                jac[k, row_t, c] = (-t0 * ws + s0 * wt) / det


@njit(cache=True, error_model="numpy")
def _rotated(rot, k, vectors, i):
    """``rot[k] @ vectors[i]`` as three scalars."""
    return (
        rot[k, 0, 0] * vectors[i, 0] + rot[k, 0, 1] * vectors[i, 1] + rot[k, 0, 2] * vectors[i, 2],
        rot[k, 1, 0] * vectors[i, 0] + rot[k, 1, 1] * vectors[i, 1] + rot[k, 1, 2] * vectors[i, 2],
        rot[k, 2, 0] * vectors[i, 0] + rot[k, 2, 1] * vectors[i, 1] + rot[k, 2, 2] * vectors[i, 2],
    )


@njit(cache=True, error_model="numpy")
def _cross(a0, a1, a2, b0, b1, b2):
    """``a x b`` as three scalars."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


_JACOBI_SWEEPS = 30  # a 6x6 matrix converges in 6-10 sweeps
_ORTHOGONAL = 2.2e-16  # columns count as orthogonal below this cosine (machine epsilon)


@njit(cache=True, error_model="numpy")
def extreme_singular_values(matrices, out):
    """Smallest and largest singular value of each 6x6 matrix, by one-sided Jacobi.

    Hestenes' method: plane rotations of column pairs until every pair is
    orthogonal to machine precision; the singular values are then the column
    norms. Each singular value comes out with a small relative error (also
    the smallest of an ill-conditioned matrix), at half the cost of LAPACK's
    batched ``gesdd`` for 6x6 matrices. Finite inputs only.

    Parameters
    ----------
    matrices : (N, 6, 6) float
    out : (N, 2) out, ``(sigma_min, sigma_max)``
    """
    a = np.empty((6, 6))
    for k in range(matrices.shape[0]):
        for i in range(6):
            for j in range(6):
                a[i, j] = matrices[k, i, j]
        for _ in range(_JACOBI_SWEEPS):
            rotated = False
            for p in range(5):
                for q in range(p + 1, 6):
                    alpha = 0.0
                    beta = 0.0
                    gamma = 0.0
                    for i in range(6):
                        alpha += a[i, p] * a[i, p]
                        beta += a[i, q] * a[i, q]
                        gamma += a[i, p] * a[i, q]
                    if gamma == 0.0 or abs(gamma) <= _ORTHOGONAL * math.sqrt(alpha * beta):
                        continue
                    rotated = True
                    zeta = (beta - alpha) / (2.0 * gamma)
                    t = 1.0 / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                    if zeta < 0.0:
                        t = -t
                    c = 1.0 / math.sqrt(1.0 + t * t)
                    s = c * t
                    for i in range(6):
                        ap = a[i, p]
                        aq = a[i, q]
                        a[i, p] = c * ap - s * aq
                        a[i, q] = s * ap + c * aq
            if not rotated:
                break
        lo = math.inf
        hi = 0.0
        for j in range(6):
            norm2 = 0.0
            for i in range(6):
                norm2 += a[i, j] * a[i, j]
            norm = math.sqrt(norm2)
            lo = min(lo, norm)
            hi = max(hi, norm)
        out[k, 0] = lo
        out[k, 1] = hi
