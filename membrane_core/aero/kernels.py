"""Compiled Biot-Savart kernels (numba): the O(N^2) part of the vortex lattice, and the
thread counts the lattice's kernels and dense linear algebra run with.

Compiled code is cached on disk in a folder named by the hash of this file's content
(under $XDG_CACHE_HOME or ~/.cache, membrane-wing/numba), so every copy of the package -
a read-only install, or an FMU extracted to a fresh temporary folder each time it is
loaded - reuses one compilation. NUMBA_CACHE_DIR, when set, wins; when no user cache
folder is writable numba's own locations (next to this file, then its user-wide folder)
are used. Kernels run in parallel over blocks of target points.
"""
from __future__ import annotations

import contextlib
import hashlib
import os
from pathlib import Path

import numpy as np
import scipy.linalg


def _seed_from_shipped(cache: Path, shipped: Path) -> None:
    """Copy kernels compiled ahead of time (an FMU ships them in resources/numba_cache,
    fmu_build.py) into an empty user cache. numba's index inside keys each entry by numba
    version, Python version and CPU, so on another machine they are ignored and the
    kernels compile as usual."""
    if not shipped.is_dir() or (cache.is_dir() and any(cache.glob("*.nbi"))):
        return
    try:
        cache.mkdir(parents=True, exist_ok=True)
        for f in shipped.glob("*.nb?"):
            tmp = cache / (f.name + f".{os.getpid()}.part")
            tmp.write_bytes(f.read_bytes())
            tmp.replace(cache / f.name)       # atomic: a second instance starting alongside is safe
    except OSError:                           # no writable cache: numba's own fallbacks apply
        return


_CACHE_FOLDER: Path | None = None


def cache_folder() -> Path | None:
    """The content-addressed folder the kernels of this file are cached in (None when
    numba's own locations are used)."""
    if os.environ.get("NUMBA_CACHE_DIR") or _CACHE_FOLDER is None or not _CACHE_FOLDER.is_dir():
        return None
    return _CACHE_FOLDER


def _install_content_addressed_cache() -> None:
    """Put a cache locator keyed by this file's content into numba's search list, just
    after the NUMBA_CACHE_DIR one. Only functions defined in this file use it."""
    try:
        from numba.core import caching
        mixin, base = caching._SourceFileBackedLocatorMixin, caching._CacheLocator
        impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # public since numba 0.59
    except AttributeError:  # a numba without these internals: keep its defaults
        return
    here = os.path.abspath(__file__)
    digest = hashlib.sha256(Path(here).read_bytes()).hexdigest()[:20]
    root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "membrane-wing" / "numba"

    class ContentAddressedLocator(mixin, base):
        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = str(root / digest)

        def get_cache_path(self):
            return self._cache_path

        def get_source_stamp(self):
            # the content, not the file's time and size: an extracted FMU has new file
            # times, and kernels compiled for the same content stay valid
            return digest

        @classmethod
        def from_function(cls, py_func, py_file):
            if os.path.abspath(py_file) != here:
                return None
            return super().from_function(py_func, py_file)

    _seed_from_shipped(root / digest, Path(here).parents[2] / "numba_cache" / digest)  # resources/membrane_core/aero/
    global _CACHE_FOLDER
    _CACHE_FOLDER = root / digest
    classes = impl._locator_classes
    if not any(c.__name__ == "ContentAddressedLocator" for c in classes):
        classes.insert(1, ContentAddressedLocator)


_install_content_addressed_cache()

import numba  # noqa: E402
from numba import njit, prange  # noqa: E402

_FOUR_PI = 4.0 * np.pi
# fastmath without "reassoc" and "contract": with them the summation order and the fused
# multiply-adds of a fresh compilation differed from those of the cached code loaded by
# later processes (results differing in the last bits), and every process - sweep
# workers, FMU copies - must return the same bits. Measured on the 2016-element arrow
# wing, the influence matrix takes 0.18 s with these flags against 0.29 s with all.
_FAST = {"nnan", "ninf", "nsz", "arcp", "afn"}
# A target closer to a vortex line than this fraction of the segment length gets no
# velocity from it: the segment's own (singular) self-induction is excluded this way.
_CORE = 1e-10


# Control points per block. The kernels run their innermost loop across a block's points,
# which compiles to SIMD (the per-point loop over segments, whose node indices jump, does
# not); a block shares one table of node terms and scatters into one row of accumulators
# per element. Measured on the 2016-element arrow wing with its image, one thread: 16
# points 0.065 s per influence matrix, 32 points 0.055 s, 64 points 0.052 s (node table
# beyond the L2 cache); 8 or fewer run scalar (0.12 s, as the per-point loop did).
_LANES = 32


@njit(cache=True, fastmath=_FAST, inline="always")
def _semi_infinite(px, py, pz, ax, ay, az, ux, uy, uz, rc):
    """Velocity at p of a unit-strength vortex from a to infinity along unit u, with a
    core of radius rc (m) as in _segment_at, 1/m."""
    rx, ry, rz = px - ax, py - ay, pz - az
    cx = uy * rz - uz * ry
    cy = uz * rx - ux * rz
    cz = ux * ry - uy * rx
    c2 = cx * cx + cy * cy + cz * cz
    r = np.sqrt(rx * rx + ry * ry + rz * rz)
    if c2 <= (_CORE * r) ** 2 or r == 0.0:
        return 0.0, 0.0, 0.0
    rc2 = rc * rc
    k = (1.0 + (ux * rx + uy * ry + uz * rz) / r) / (_FOUR_PI * np.sqrt(c2 * c2 + rc2 * rc2))
    return k * cx, k * cy, k * cz


@njit(cache=True, fastmath=_FAST)
def _segment_constants(nodes, seg_ends, core):
    """Per copy and segment (c, s, 5): r0 = b - a, the self-induction threshold
    (_CORE |r0|^2)^2 and the core term (r_c |r0|)^4 of _segment_at, which depend on the
    segment alone."""
    copies, ns = nodes.shape[0], seg_ends.shape[0]
    out = np.empty((copies, ns, 5))
    for c in range(copies):
        for j in range(ns):
            a, b = seg_ends[j, 0], seg_ends[j, 1]
            r0x = nodes[c, b, 0] - nodes[c, a, 0]
            r0y = nodes[c, b, 1] - nodes[c, a, 1]
            r0z = nodes[c, b, 2] - nodes[c, a, 2]
            l2 = r0x * r0x + r0y * r0y + r0z * r0z
            rc2 = core * l2 * core * l2
            out[c, j, 0], out[c, j, 1], out[c, j, 2] = r0x, r0y, r0z
            out[c, j, 3] = (_CORE * l2) ** 2
            out[c, j, 4] = rc2 * rc2
    return out


@njit(cache=True, fastmath=_FAST, inline="always")
def _block(points, i0, lanes):
    """(3, lanes): points[i0:i0 + lanes] transposed, so a block's coordinates are contiguous."""
    p = np.empty((3, lanes))
    for l in range(lanes):
        p[0, l], p[1, l], p[2, l] = points[i0 + l, 0], points[i0 + l, 1], points[i0 + l, 2]
    return p


@njit(cache=True, fastmath=_FAST, inline="always")
def _node_terms(p, nodes, rel):
    """rel (n, 6, lanes): p_l - x_k and its unit vector for every node k and block point l
    (zero at the node itself): the parts of _segment_at shared by the segments meeting at
    a node."""
    lanes = p.shape[1]
    for q in range(nodes.shape[0]):
        xq, yq, zq = nodes[q, 0], nodes[q, 1], nodes[q, 2]
        for l in range(lanes):
            rx, ry, rz = p[0, l] - xq, p[1, l] - yq, p[2, l] - zq
            r = np.sqrt(rx * rx + ry * ry + rz * rz)
            rel[q, 0, l], rel[q, 1, l], rel[q, 2, l] = rx, ry, rz
            off = r > 0.0
            rel[q, 3, l] = rx / r if off else 0.0
            rel[q, 4, l] = ry / r if off else 0.0
            rel[q, 5, l] = rz / r if off else 0.0


@njit(cache=True, fastmath=_FAST, inline="always")
def _segment_at(rel, a, b, const, l):
    """Velocity at block point l of a unit-strength straight vortex from a to b (Katz &
    Plotkin 2001, eq. 10.115) with a finite core of radius core * |b - a|: at distance h
    from the line the 1/h^2 factor becomes 1/sqrt(h^4 + r_c^4) (the n = 2 core of Vatistas
    et al., Exp. Fluids 11, 1991), so the velocity stays below 1/(2 sqrt(2) pi r_c) and is
    the Biot-Savart value to 0.7 % beyond 3 r_c. Here the point's distances to the nodes
    are rel (_node_terms) and the segment's own terms const (5,) (_segment_constants).
    Returns (vx, vy, vz), 1/m; zero within the self-induction threshold."""
    r1x, r1y, r1z = rel[a, 0, l], rel[a, 1, l], rel[a, 2, l]
    r2x, r2y, r2z = rel[b, 0, l], rel[b, 1, l], rel[b, 2, l]
    cx = r1y * r2z - r1z * r2y
    cy = r1z * r2x - r1x * r2z
    cz = r1x * r2y - r1y * r2x
    c2 = cx * cx + cy * cy + cz * cz
    k = (const[0] * (rel[a, 3, l] - rel[b, 3, l]) + const[1] * (rel[a, 4, l] - rel[b, 4, l])
         + const[2] * (rel[a, 5, l] - rel[b, 5, l])) / (_FOUR_PI * np.sqrt(c2 * c2 + const[4]))
    k = k if c2 > const[3] else 0.0       # a select, not a branch: the lane loop stays SIMD
    return k * cx, k * cy, k * cz


@njit(cache=True, parallel=True, fastmath=_FAST)
def influence_matrix(points, normals, nodes, seg_ends, seg_elem, seg_sign, leg_p, leg_u, leg_elem, leg_sign,
                     copy_sign, core, leg_core):
    """Normal velocity at each control point per unit loop strength of each element.

    points, normals (m, 3); nodes (c, n, 3) m: the lattice nodes (copy 0) and their mirror
    images; seg_ends (s, 2) int: each bound segment from nodes[:, seg_ends[j, 0]] to
    nodes[:, seg_ends[j, 1]] in every copy; seg_elem (s, 2) int element indices (-1 = none)
    with seg_sign (s, 2) the loop's sense along the segment; leg_p, leg_u (c, l, 3) wake
    legs (start, unit direction) per copy with leg_elem, leg_sign (l, 2); copy_sign (c,)
    +-1: -1 for a copy whose segments and legs run backwards (an odd image). core: vortex
    core radius as a fraction of each segment's length; leg_core (l,) m: the legs' core
    radii (zeros: no core). Each unique segment is evaluated once per copy and scattered to
    its (at most two) loops, segments of all copies first, then legs; the distances to a
    copy's nodes are computed once per point and shared by the segments meeting there
    (Katz & Plotkin eq. 10.115 in the form of _segment_at). Returns (m, m) 1/m in Fortran
    (column-major) order, the order LAPACK factors in place: a block's rows are summed in
    a local buffer and stored once, so no copy of the matrix is made later.
    """
    m = points.shape[0]
    copies, n = nodes.shape[0], nodes.shape[1]
    ns, nl = seg_ends.shape[0], leg_p.shape[1]
    out_t = np.empty((m, m))        # out_t[j, i] = A[i, j]; A = out_t.T is column-major
    const = _segment_constants(nodes, seg_ends, core)
    for blk in prange((m + _LANES - 1) // _LANES):
        i0 = blk * _LANES
        lanes = min(_LANES, m - i0)
        p = _block(points, i0, lanes)
        nrm = _block(normals, i0, lanes)
        rel = np.empty((n, 6, lanes))
        acc = np.zeros((m + 1, lanes))  # acc[e, l] = A[i0 + l, e]; row m takes absent loops
        for c in range(copies):
            _node_terms(p, nodes[c], rel)
            for j in range(ns):
                a, b = seg_ends[j, 0], seg_ends[j, 1]
                cj = const[c, j]
                e0 = seg_elem[j, 0] if seg_elem[j, 0] >= 0 else m
                e1 = seg_elem[j, 1] if seg_elem[j, 1] >= 0 else m
                s0, s1 = seg_sign[j, 0] * copy_sign[c], seg_sign[j, 1] * copy_sign[c]
                for l in range(lanes):
                    vx, vy, vz = _segment_at(rel, a, b, cj, l)
                    w = vx * nrm[0, l] + vy * nrm[1, l] + vz * nrm[2, l]
                    acc[e0, l] += s0 * w
                    acc[e1, l] += s1 * w
        for c in range(copies):
            for j in range(nl):
                ax, ay, az = leg_p[c, j, 0], leg_p[c, j, 1], leg_p[c, j, 2]
                ux, uy, uz = leg_u[c, j, 0], leg_u[c, j, 1], leg_u[c, j, 2]
                e0 = leg_elem[j, 0] if leg_elem[j, 0] >= 0 else m
                e1 = leg_elem[j, 1] if leg_elem[j, 1] >= 0 else m
                s0, s1 = leg_sign[j, 0] * copy_sign[c], leg_sign[j, 1] * copy_sign[c]
                for l in range(lanes):
                    vx, vy, vz = _semi_infinite(p[0, l], p[1, l], p[2, l], ax, ay, az, ux, uy, uz, leg_core[j])
                    w = vx * nrm[0, l] + vy * nrm[1, l] + vz * nrm[2, l]
                    acc[e0, l] += s0 * w
                    acc[e1, l] += s1 * w
        for e in range(m):
            for l in range(lanes):
                out_t[e, i0 + l] = acc[e, l]
    return out_t.T


@njit(cache=True, parallel=True, fastmath=_FAST)
def induced_velocity(points, nodes, seg_ends, seg_gamma, leg_p, leg_u, leg_gamma, copy_sign, core, leg_core):
    """Velocity (p, 3) m/s induced at points (p, 3) by segments (nodes, seg_ends as in
    influence_matrix) of strength seg_gamma (s,) m^2/s and wake legs of strength
    leg_gamma (l,), both the same in every copy, copy_sign and cores as in
    influence_matrix. A segment passing through a point (its own midpoint) contributes
    nothing there."""
    m = points.shape[0]
    copies, n = nodes.shape[0], nodes.shape[1]
    ns, nl = seg_ends.shape[0], leg_p.shape[1]
    out = np.empty((m, 3))
    const = _segment_constants(nodes, seg_ends, core)
    for blk in prange((m + _LANES - 1) // _LANES):
        i0 = blk * _LANES
        lanes = min(_LANES, m - i0)
        p = _block(points, i0, lanes)
        rel = np.empty((n, 6, lanes))
        # three separate sums: rows of one (3, lanes) array would keep the lane loop scalar
        sx, sy, sz = np.zeros(lanes), np.zeros(lanes), np.zeros(lanes)
        for c in range(copies):
            _node_terms(p, nodes[c], rel)
            for j in range(ns):
                if seg_gamma[j] == 0.0:
                    continue
                g = seg_gamma[j] * copy_sign[c]
                a, b = seg_ends[j, 0], seg_ends[j, 1]
                cj = const[c, j]
                for l in range(lanes):
                    vx, vy, vz = _segment_at(rel, a, b, cj, l)
                    sx[l] += g * vx
                    sy[l] += g * vy
                    sz[l] += g * vz
        for c in range(copies):
            for j in range(nl):
                if leg_gamma[j] == 0.0:
                    continue
                g = leg_gamma[j] * copy_sign[c]
                ax, ay, az = leg_p[c, j, 0], leg_p[c, j, 1], leg_p[c, j, 2]
                ux, uy, uz = leg_u[c, j, 0], leg_u[c, j, 1], leg_u[c, j, 2]
                for l in range(lanes):
                    vx, vy, vz = _semi_infinite(p[0, l], p[1, l], p[2, l], ax, ay, az, ux, uy, uz, leg_core[j])
                    sx[l] += g * vx
                    sy[l] += g * vy
                    sz[l] += g * vz
        for l in range(lanes):
            out[i0 + l, 0], out[i0 + l, 1], out[i0 + l, 2] = sx[l], sy[l], sz[l]
    return out


# Below this many point-segment evaluations a kernel call takes well under a millisecond
# per thread and the threads' start-up and contention cost more than they save (measured:
# a 100-element sail step ran 6x faster single-threaded on a loaded 2-core machine).
_PARALLEL_WORK = 2_000_000


@contextlib.contextmanager
def threads_for(work: int):
    """Run the kernel calls inside single-threaded when `work` (points x segments) is
    small, with numba's configured threads otherwise."""
    if work >= _PARALLEL_WORK:
        yield
        return
    previous = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(previous)


_BLAS = None
# A dense factorisation or many-column solve of at least this many floating-point
# operations runs on two BLAS threads (dense_threads). Measured on this 2-core machine,
# one thread against two in one run: the dense stability test of the 4096-element mainsail
# (6241 dofs: A^-1 B 6.3 -> 2.7 s, LU 3.9 -> 2.4 s), its whole stability test 12.4-13.5 s
# (Woodbury) -> 8.8-9.8 s (dense), the 1024-element one 0.36-0.48 -> 0.29-0.40 s; the
# 400-element test (0.03 s, 0.1 GFlop) gains a few ms, not worth a thread pool.
_DENSE_WORK = 1e9
_DENSE_SERIAL = [0]          # > 0 inside serial_dense()


def _controller():
    global _BLAS
    if _BLAS is None:
        from threadpoolctl import ThreadpoolController
        _BLAS = ThreadpoolController()       # scanning the loaded libraries costs ~2 ms: once
    return _BLAS


def dense_threads(flops: float):
    """Context: the dense algebra inside (one operation of `flops` floating-point
    operations) on two BLAS threads when it is large (_DENSE_WORK) and the machine has two
    cores, else on the thread count already set (one_blas_thread). Two, not every core:
    the thread count decides the rounding, so every machine with two or more cores gets
    the same bits. Inside serial_dense() nothing changes."""
    threads = min(2, os.cpu_count() or 1)
    if flops < _DENSE_WORK or threads < 2 or _DENSE_SERIAL[0]:
        return contextlib.nullcontext()
    return _controller().limit(limits=threads, user_api="blas")


def lu_factor(a: np.ndarray, *, overwrite_a: bool = False) -> tuple:
    """scipy.linalg.lu_factor of the square a (no finiteness check), on two BLAS threads
    when it is large (dense_threads with the LU's 2/3 n^3 flops)."""
    with dense_threads(2.0 / 3.0 * a.shape[0] ** 3):
        return scipy.linalg.lu_factor(a, overwrite_a=overwrite_a, check_finite=False)


@contextlib.contextmanager
def serial_dense():
    """Context: dense_threads keeps one thread - for runs that are parallel across
    processes already (a sweep's workers), where a second BLAS thread per process would
    oversubscribe the cores."""
    _DENSE_SERIAL[0] += 1
    try:
        yield
    finally:
        _DENSE_SERIAL[0] -= 1


def one_blas_thread():
    """Context: dense linear algebra (the influence LU, the coupled tangent) on one BLAS
    thread. These matrices (up to a few thousand rows) gain little from threads, and on a
    shared machine a thread pool costs more than it gains: measured on 2 busy cores, LU of
    1024 x 1024 0.12 s with the default threads, 0.05 s with one; the single-precision LU
    of the 2016-element rigid lattice 0.056 s with one, 0.08-0.25 s with two. One thread
    also gives every process - a sweep worker, the FMU worker, a machine with more cores -
    the same rounding. The largest operations inside take two threads (dense_threads)."""
    return _controller().limit(limits=1, user_api="blas")
