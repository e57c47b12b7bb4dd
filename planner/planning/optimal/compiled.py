"""The optimal-control problem's functions as generated C, compiled once and cached on disk.

CasADi generates C for the NLP's functions (cost, constraints, gradient,
constraint Jacobian) from the unexpanded problem, so the per-node functions
appear once and are called in a loop; the system C compiler builds a shared
library, kept in the cache directory under a name keyed by everything the
code depends on (the caller's key, the CasADi version, the source of the
modules that write the expressions). IPOPT then evaluates compiled code
instead of CasADi's virtual machine. Otherwise the problem is expanded to
CasADi ``SX`` and evaluated by its virtual machine: same answer.

``PLANAR_OPTIMAL_CODEGEN`` chooses:

* ``auto`` (the default): a library already in the cache is used; on a miss
  this process uses ``SX``, and the C is written and compiled by a detached
  background compiler (one per library at a time, under a lock file), for the
  next process that builds the problem (a service worker, the next run);
* ``1``: compile now and wait (minutes per size), then use it;
* ``0``: never (``SX`` only; the test suite sets this).

Without a C compiler on the path, or if writing the C fails, ``SX`` is used.

Measured (``docs/planning.md``): model evaluation about 2.5x faster, a warm
plan about 1.5x, and a fresh process's first plan about 3x (no ``SX``
expansion); compiling one size takes 1-3 minutes of one core, once per
machine and source version, which is why it runs in the background.

The cache directory is ``$PLANAR_CACHE_DIR/optimal`` or
``~/.cache/planar-robot/optimal``. A library is written under a temporary
name and renamed into place, so processes building the same one at once do
not see half a file. Each use marks a library's time; before another one is
compiled, the least recently used beyond :data:`CACHE_LIMIT` are removed
(libraries of older source versions are never used again; a process that
loaded one keeps its mapping).
"""

from __future__ import annotations

import hashlib
import logging
import os
import shlex
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

import casadi as ca

__all__ = [
    "CACHE_LIMIT",
    "CODEGEN_ENV",
    "STALE_LOCK_S",
    "cache_dir",
    "cached_library",
    "compiled_solver",
    "library_path",
    "prune_cache",
    "solver_from",
]

logger = logging.getLogger(__name__)

CODEGEN_ENV = "PLANAR_OPTIMAL_CODEGEN"
"""``auto`` (default), ``1`` (compile and wait) or ``0`` (never): see the module docstring."""
_COMPILE_FLAGS = ("-O1", "-fPIC", "-shared")
_COMPILE_TIMEOUT_S = 600.0
STALE_LOCK_S = 1800.0
"""A background compile's lock older than this (s) is taken to be abandoned."""
CACHE_LIMIT = 24
"""Libraries kept in the cache: before one more is compiled, the least recently used go."""
_SOURCES = (
    "planner/planning/optimal/compiled.py",
    "planner/planning/optimal/*problem.py",  # every module that writes a problem
    "planner/dynamics/casadi_form.py",
    "planner/dynamics/_generated_casadi.py",
    "planner/dynamics/model.py",
    "planner/dynamics/layout.py",
    "planner/kinematics/casadi_form.py",
)
"""The files whose text keys a library (patterns under the repository or site root)."""


def cache_dir() -> Path:
    """Where compiled problems are kept."""
    root = os.environ.get("PLANAR_CACHE_DIR")
    base = Path(root) if root else Path.home() / ".cache" / "planar-robot"
    return base / "optimal"


def _source_digest() -> str:
    top = Path(__file__).resolve().parents[3]
    digest = hashlib.sha256(ca.CasadiMeta.version().encode())
    for pattern in _SOURCES:
        paths = sorted(top.glob(pattern))
        for path in paths:
            digest.update(path.relative_to(top).as_posix().encode() + path.read_bytes())
        if not paths:
            digest.update(pattern.encode())
    return digest.hexdigest()[:16]


def _codegen_mode() -> str:
    mode = os.environ.get(CODEGEN_ENV, "auto").strip().lower()
    if mode not in ("auto", "0", "1"):
        logger.warning("%s=%r is not auto, 0 or 1; using auto", CODEGEN_ENV, mode)
        return "auto"
    return mode


def _compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "cc"))


def compiled_solver(
    nlp: dict[str, Any], key: str, hessian: str = "limited-memory"
) -> str | dict[str, Any]:
    """The compiled library of ``nlp`` (its path), or ``nlp`` itself without a compiler.

    Parameters
    ----------
    nlp : dict
        CasADi NLP (``x``, ``p``, ``f``, ``g``) over ``MX``.
    key : str
        What ``nlp`` depends on besides the source code (robot, size,
        structure).
    hessian : str
        IPOPT's ``hessian_approximation``: with ``"exact"`` the library holds
        the Hessian of the Lagrangian too.
    """
    mode = _codegen_mode()
    cc = _compiler() if mode != "0" else None
    if cc is None:
        return nlp
    lib = library_path(key, hessian)
    if _used(lib):
        return str(lib)
    prune_cache(CACHE_LIMIT - 1)
    try:
        if mode == "1":
            _compile(nlp, lib, cc, hessian)
            return str(lib)
        _compile_in_background(nlp, lib, cc, hessian)
    except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
        logger.warning("compiling the optimal-control problem failed (%s); using SX", exc)
    return nlp


def cached_library(key: str, hessian: str = "limited-memory") -> str | None:
    """The path of the compiled library of a problem if it is on disk and may be used."""
    if _codegen_mode() == "0":
        return None
    lib = library_path(key, hessian)
    return str(lib) if _used(lib) else None


def _used(lib: Path) -> bool:
    """Whether ``lib`` is on disk; if so its time is set to now (it was just used)."""
    try:
        os.utime(lib)
    except FileNotFoundError:
        return False
    except OSError:  # a read-only cache can still be used
        return lib.exists()
    return True


def prune_cache(keep: int = CACHE_LIMIT) -> list[Path]:
    """Remove all but the ``keep`` most recently used libraries of the cache; the removed.

    Parameters
    ----------
    keep : int
        How many libraries to keep (by modification time, which each use sets).

    Returns
    -------
    list of Path
        The libraries removed, least recently used first.
    """
    libraries = sorted(cache_dir().glob("optimal_*.so"), key=_mtime, reverse=True)
    removed = []
    for lib in reversed(libraries[max(keep, 0) :]):
        try:
            lib.unlink()
        except OSError as exc:
            logger.warning("cannot remove the unused library %s: %s", lib, exc)
            continue
        removed.append(lib)
    if removed:
        logger.info("removed %d least recently used compiled problems", len(removed))
    return removed


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except FileNotFoundError:
        return 0.0


def library_path(key: str, hessian: str = "limited-memory") -> Path:
    """Where the compiled library of a problem (``key``, ``hessian``) is cached."""
    digest = hashlib.sha256((key + hessian + _source_digest()).encode()).hexdigest()
    return cache_dir() / f"optimal_{digest[:20]}.so"


def _write_c(nlp: dict[str, Any], lib: Path, hessian: str, directory: Path) -> Path:
    """The C source of ``nlp``'s solver functions, written in ``directory``."""
    name = lib.stem
    options: dict[str, Any] = {"expand": False, "ipopt": {"hessian_approximation": hessian}}
    builder = ca.nlpsol(name, "ipopt", nlp, options)
    cwd = os.getcwd()
    try:
        os.chdir(directory)
        builder.generate_dependencies(f"{name}.c")
    finally:
        os.chdir(cwd)
    return directory / f"{name}.c"


def _compile_command(cc: str, source: Path, out: Path) -> list[str]:
    return [cc, *_COMPILE_FLAGS, str(source), "-o", str(out), "-lm"]


def _compile(nlp: dict[str, Any], lib: Path, cc: str, hessian: str) -> None:
    lib.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
        source = _write_c(nlp, lib, hessian, Path(tmp))
        out = Path(tmp) / lib.name
        subprocess.run(
            _compile_command(cc, source, out),
            check=True,
            capture_output=True,
            timeout=_COMPILE_TIMEOUT_S,
        )
        os.replace(out, lib)


def _compile_in_background(nlp: dict[str, Any], lib: Path, cc: str, hessian: str) -> bool:
    """Write the C of ``nlp`` and start a detached compiler that renames into ``lib``.

    Returns False if another process holds the lock of ``lib`` (it is
    compiling the same library). The compiler runs at low priority in its own
    session; its working directory (source, partial output, lock) is removed
    when it ends, whether it succeeded or not.
    """
    lib.parent.mkdir(parents=True, exist_ok=True)
    lock = lib.with_suffix(".lock")
    try:
        if time.time() - lock.stat().st_mtime > STALE_LOCK_S:
            lock.unlink(missing_ok=True)
    except FileNotFoundError:
        pass
    try:
        os.close(os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return False
    tmp = Path(tempfile.mkdtemp(dir=lib.parent))
    try:
        source = _write_c(nlp, lib, hessian, tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        lock.unlink(missing_ok=True)
        raise
    out = tmp / lib.name
    compile_cmd = " ".join(shlex.quote(a) for a in _compile_command(cc, source, out))
    script = (
        f"(nice -n 10 {compile_cmd} && mv -f {shlex.quote(str(out))} {shlex.quote(str(lib))}; "
        f"rm -rf {shlex.quote(str(tmp))} {shlex.quote(str(lock))}) &"
    )
    # The shell puts the compile in the background and exits at once: the
    # compiler is re-parented, so no child of ours is left to reap, and it holds
    # none of our pipes open (a caller reading our output is not kept waiting).
    subprocess.run(
        ["sh", "-c", script],
        check=True,
        start_new_session=True,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        timeout=30,
    )
    logger.info("compiling %s in the background", lib.name)
    return True


def solver_from(source: str | dict[str, Any], options: dict[str, Any]) -> ca.Function:
    """An IPOPT ``nlpsol`` of a compiled library or of an NLP (expanded to ``SX``)."""
    opts: dict[str, Any] = {"print_time": False, "ipopt": options}
    if isinstance(source, str):
        return ca.nlpsol("optimal", "ipopt", source, opts)
    return ca.nlpsol("optimal", "ipopt", source, {**opts, "expand": True})
