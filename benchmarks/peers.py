"""Peer vortex-lattice codes for side-by-side benchmarking.

Two third-party VLM codes are wrapped behind the same call shape, so the
project's own solver can be compared with them on a simple planar
trapezoidal / triangular wing:

* :func:`run_aerosandbox` -- AeroSandbox ``asb.VortexLatticeMethod``
  (pure NumPy, horseshoe vortices, dense ``np.linalg.solve``).
* :func:`run_avl` -- AVL's Fortran core through the ``optvl`` package
  (``optvl.OVLSolver``).

Geometry convention (both peers)
--------------------------------
``corners = [LE root, TE root, TE tip, LE tip]`` in metres, wing frame
(x downstream, y spanwise to starboard, z up).  That is the starboard half
wing.  It is mirrored about the plane y = 0 (AeroSandbox
``Wing(symmetric=True)``, AVL ``YDUPLICATE 0.0``), so the root must lie on
y = 0.  Root and tip chords must be parallel to x (no twist, no incidence).
The wing is a flat plate (zero camber).  Reference values are for the full
(two-sided) wing: S_ref = 2 * (half-wing area), b_ref = 2 * semispan,
c_ref = mean aerodynamic chord.

Zero tip chord
--------------
Both peers take a tip chord of exactly 0 (taper ratio 0, e.g. the 45-degree
arrow wing).  No small tip chord is substituted.  The outboard strip is then
made of triangular panels whose outer bound-vortex ends all meet at the tip
point.  Both codes handle that without trouble: AVL with tip chord 0 and with
tip chord 1e-3 * c_root differ by 0.1 % in CL.

Discretisation
--------------
Uniform spacing in both directions for both peers, giving the same lattice.
Each panel carries a bound vortex at its 1/4-chord line, a control point at
its 3/4-chord line, and trailing legs parallel to +x.  With the same
``n_chord, n_span`` the two codes give the same CL and near-field CDi to
about 1e-7 relative (checked at 4x8 and 12x24).

Unknowns (``n_unknowns``)
-------------------------
Both peers solve the full two-sided lattice.  Neither one uses the mirror
symmetry to halve the system:

* AeroSandbox meshes both halves (``run_symmetric_if_possible`` raises
  NotImplementedError in 4.2.x).  n_unknowns = 2 * n_chord * n_span (with
  ``mirror=False``: n_chord * n_span).
* AVL's ``YDUPLICATE`` makes a real mirrored image surface.  AVL's
  ``iYsym = 1`` image method is *not* used here.
  n_unknowns = NVOR = 2 * n_chord * n_span, read back from the solver.

Induced drag
------------
``CDi`` is each peer's own main induced-drag output:

* AeroSandbox: only a near-field (Kutta-Joukowski on the bound legs) ``CD``
  is available.  That value is ``CDi``.  ``CDi_trefftz`` is a Trefftz-plane
  value that *this module* computes from AeroSandbox's vortex strengths
  (2-D point vortices at the trailing-leg positions).  AeroSandbox does not
  compute it.
* AVL: ``CDi`` = ``CDff``, AVL's own Trefftz-plane value.  ``CDi_nearfield``
  = AVL's ``CDi`` (``CDITOT``, surface-force integration).

Timing and memory
-----------------
``time_s`` is the best of 3 ``perf_counter`` wall times of the solve step
only (imports and solver construction are excluded):

* AeroSandbox: ``VortexLatticeMethod(...).run()``, which covers meshing, AIC
  assembly, LU solve and force evaluation.  NumPy/OpenBLAS may use several
  threads.
* AVL: ``OVLSolver.execute_run()``.  Before each repeat the AVL cache flags
  LAIC/LSRD/LVEL/LSOL are cleared.  Otherwise the 2nd and 3rd calls would
  reuse the factorised AIC and measure only part of the work
  (``time_s_cached`` reports that re-use time).

``peak_mem_mb``:

* AeroSandbox: the tracemalloc peak during one extra (untimed) solve.
  NumPy reports its buffers to tracemalloc.
* AVL: tracemalloc sees nothing, because AVL uses static Fortran COMMON
  arrays sized for NVMAX = 5000 vortices.  The value is resource based: the
  growth of the resident-set high-water mark (VmHWM, after resetting it
  through /proc/self/clear_refs) during the *first* solve on a fresh solver
  instance.  Linux only.  Otherwise it is None.

``peak_mem_method`` names the method that was used.

optvl quirks
------------
* Every ``OVLSolver`` copies ``libavl*.so`` to a temp package and dlopens
  it.  The library is never unloaded, so each instance keeps its touched
  COMMON-block pages (about 250 MB at 2000 vortices) until the process ends,
  even after ``del``.  :func:`run_avl` therefore caches one solver per
  distinct geometry (see :func:`clear_avl_cache`; clearing the cache does
  NOT give that memory back).
* optvl's MExt raises "tmp directory collision" if the temp dir is already on
  sys.path (e.g. running ``python -c`` from /tmp).  :func:`run_avl` hides
  such sys.path entries while it builds the solver.
* Hard limits: NVMAX = 5000 vortices, NSMAX = 500 strips in total (both
  halves).  With YDUPLICATE: 2 * n_chord * n_span <= 5000 and
  2 * n_span <= 500.
"""

from __future__ import annotations

import gc
import importlib.metadata
import os
import platform
import sys
import tempfile
import time
import tracemalloc
from typing import Sequence

import numpy as np

N_REPEATS = 3

__all__ = [
    "run_aerosandbox",
    "run_avl",
    "peer_versions",
    "arrow_wing_corners",
    "clear_avl_cache",
]


# --------------------------------------------------------------------------
# geometry helpers
# --------------------------------------------------------------------------
def arrow_wing_corners(semispan: float = 1.0, aspect_ratio: float = 4.5):
    """Corners of the taper-ratio-0 delta ("arrow") wing with LE sweep 45 deg.

    Full-wing AR = (2 s)^2 / (c_r s) = 4 s / c_r, so c_r = 4 s / AR.  With
    AR = 4.5 the trailing edge is swept forward (tip at x = s < c_r).
    """
    s = float(semispan)
    cr = 4.0 * s / aspect_ratio
    return [[0.0, 0.0, 0.0], [cr, 0.0, 0.0], [s, s, 0.0], [s, s, 0.0]]


def _parse_corners(corners):
    """Validate corners; return (root_le, c_root, tip_le, c_tip, derived refs)."""
    c = np.asarray(corners, dtype=float)
    if c.shape != (4, 3):
        raise ValueError("corners must be 4 points [LE root, TE root, TE tip, LE tip], each (x, y, z)")
    le_r, te_r, te_t, le_t = c
    tol = 1e-12 * max(1.0, np.abs(c).max())
    if abs(le_r[1]) > tol or abs(te_r[1]) > tol:
        raise ValueError("root chord must lie on the symmetry plane y = 0")
    for le, te, name in ((le_r, te_r, "root"), (le_t, te_t, "tip")):
        if abs(le[1] - te[1]) > tol or abs(le[2] - te[2]) > tol:
            raise ValueError(f"{name} chord must be parallel to x (no twist / incidence)")
        if te[0] < le[0] - tol:
            raise ValueError(f"{name} TE upstream of LE")
    c_root = te_r[0] - le_r[0]
    c_tip = max(te_t[0] - le_t[0], 0.0)
    semispan = le_t[1] - le_r[1]
    if semispan <= 0 or c_root <= 0:
        raise ValueError("need positive semispan and root chord")
    half_area = 0.5 * (c_root + c_tip) * semispan
    lam = c_tip / c_root
    mac = (2.0 / 3.0) * c_root * (1 + lam + lam**2) / (1 + lam)
    refs = {"S_ref": 2.0 * half_area, "b_ref": 2.0 * semispan, "c_ref": mac}
    return le_r, c_root, le_t, c_tip, refs


def _rss_mb():
    """(VmRSS, VmHWM) in MB from /proc/self/status, or (None, None)."""
    try:
        vals = {}
        with open("/proc/self/status") as f:
            for line in f:
                k, v = line.split(":", 1)
                if k in ("VmRSS", "VmHWM"):
                    vals[k] = int(v.split()[0]) / 1024.0
        return vals.get("VmRSS"), vals.get("VmHWM")
    except OSError:
        return None, None


def _reset_hwm() -> bool:
    """Reset the VmHWM counter of this process (Linux >= 4.0)."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def _trefftz_cdi(left, right, gamma, v_inf, s_ref):
    """Trefftz-plane induced drag of a horseshoe lattice with trailing legs along +x.

    left/right: (N, 3) bound-leg end points; gamma: (N,) strengths with the
    AeroSandbox convention (filament runs +inf -> left -> right -> +inf).
    Horseshoes that share a Trefftz-plane trace (the chordwise panels of a
    strip) are merged first, so the cost is O(n_strips^2).
    """
    left = np.asarray(left, float)
    right = np.asarray(right, float)
    gamma = np.asarray(gamma, float)
    key = np.round(np.hstack([left[:, 1:], right[:, 1:]]), 12)
    uniq, inv = np.unique(key, axis=0, return_inverse=True)
    inv = np.ravel(inv)
    g = np.bincount(inv, weights=gamma, minlength=len(uniq))
    yl, zl, yr, zr = uniq.T
    # 2-D vortices (axis +x): right leg +g, left leg -g
    ys = np.concatenate([yr, yl])
    zs = np.concatenate([zr, zl])
    gs = np.concatenate([g, -g])
    ym, zm = 0.5 * (yl + yr), 0.5 * (zl + zr)
    dy = ym[:, None] - ys[None, :]
    dz = zm[:, None] - zs[None, :]
    r2 = dy**2 + dz**2
    r2[r2 == 0] = np.inf
    v = np.sum(gs * (-dz) / (2 * np.pi * r2), axis=1)
    w = np.sum(gs * dy / (2 * np.pi * r2), axis=1)
    ty, tz = yr - yl, zr - zl
    vn_len = v * (-tz) + w * ty  # (V . n_hat) * segment length
    return float(-np.sum(g * vn_len) / (v_inf**2 * s_ref))


# --------------------------------------------------------------------------
# AeroSandbox
# --------------------------------------------------------------------------
def _asb_airplane(corners, mirror):
    import aerosandbox as asb

    le_r, c_root, le_t, c_tip, refs = _parse_corners(corners)
    foil = asb.Airfoil("naca0012")  # symmetric section -> camber line z == 0 exactly
    wing = asb.Wing(
        name="wing",
        symmetric=bool(mirror),
        xsecs=[
            asb.WingXSec(xyz_le=list(le_r), chord=c_root, airfoil=foil),
            asb.WingXSec(xyz_le=list(le_t), chord=c_tip, airfoil=foil),
        ],
    )
    if mirror:
        s_ref, b_ref = refs["S_ref"], refs["b_ref"]
    else:
        s_ref, b_ref = refs["S_ref"] / 2, refs["b_ref"] / 2
    airplane = asb.Airplane(
        name="peer", xyz_ref=[0.0, 0.0, 0.0], wings=[wing], s_ref=s_ref, c_ref=refs["c_ref"], b_ref=b_ref
    )
    return airplane


def run_aerosandbox(
    corners: Sequence[Sequence[float]],
    n_chord: int,
    n_span: int,
    alpha_deg: float,
    mirror: bool = True,
) -> dict:
    """Solve the planar wing with AeroSandbox's ``VortexLatticeMethod``.

    Parameters
    ----------
    corners : [LE root, TE root, TE tip, LE tip] of the starboard half wing (m).
        Tip chord 0 is allowed and used as given.
    n_chord : chordwise panels (``chordwise_resolution``), uniform (np.linspace).
    n_span : spanwise panels per half wing (``spanwise_resolution``, applied
        per wing section; here there is one section), uniform (np.linspace).
    alpha_deg : angle of attack in degrees (V = 1 m/s, sea-level ISA density;
        coefficients do not depend on either).
    mirror : True -> ``Wing(symmetric=True)``.  AeroSandbox meshes and solves
        *both* halves (2*n_chord*n_span unknowns), with references for the
        full wing.  False -> an isolated half wing (a different physical
        problem, references for the half wing).  Only useful for diagnostics.

    Returns
    -------
    dict with CL, CDi (AeroSandbox near-field CD), CDi_nearfield (same value),
    CDi_trefftz (computed by this module from AeroSandbox's vortex strengths),
    n_unknowns, time_s (best of 3, ``run()`` only), time_s_all, peak_mem_mb
    (tracemalloc peak of one extra solve), peak_mem_mb_rss (VmHWM growth
    during the first timed solve; underestimates when freed heap is reused),
    peak_mem_method, n_chord, n_span.
    """
    import aerosandbox as asb

    n_chord, n_span = int(n_chord), int(n_span)
    airplane = _asb_airplane(corners, mirror)
    op = asb.OperatingPoint(velocity=1.0, alpha=float(alpha_deg), beta=0.0)

    def make():
        return asb.VortexLatticeMethod(
            airplane=airplane,
            op_point=op,
            spanwise_resolution=n_span,
            spanwise_spacing_function=np.linspace,
            chordwise_resolution=n_chord,
            chordwise_spacing_function=np.linspace,
        )

    times = []
    rss_peak = None
    out = vlm = None
    for i in range(N_REPEATS):
        vlm = make()
        gc.collect()
        if i == 0:
            have_hwm = _reset_hwm()
            rss0, _ = _rss_mb()
        t0 = time.perf_counter()
        out = vlm.run()
        times.append(time.perf_counter() - t0)
        if i == 0 and have_hwm and rss0 is not None:
            rss_peak = _rss_mb()[1] - rss0

    # memory: one extra, untimed solve under tracemalloc
    vlm_m = make()
    gc.collect()
    tracemalloc.start()
    try:
        vlm_m.run()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    del vlm_m

    cdi_tr = _trefftz_cdi(
        vlm.left_vortex_vertices,
        vlm.right_vortex_vertices,
        vlm.vortex_strengths,
        float(np.linalg.norm(vlm.steady_freestream_velocity)),
        airplane.s_ref,
    )
    n_unknowns = int(np.size(vlm.vortex_strengths))
    return {
        "CL": float(out["CL"]),
        "CDi": float(out["CD"]),
        "CDi_nearfield": float(out["CD"]),
        "CDi_trefftz": cdi_tr,
        "n_unknowns": n_unknowns,
        "time_s": min(times),
        "time_s_all": times,
        "peak_mem_mb": peak / 2**20,
        "peak_mem_mb_rss": rss_peak,
        "peak_mem_method": "tracemalloc peak during one run() (NumPy buffers)",
        "n_chord": n_chord,
        "n_span": n_span,
    }


# --------------------------------------------------------------------------
# AVL via optvl
# --------------------------------------------------------------------------
_AVL_CACHE: dict = {}


def clear_avl_cache():
    """Drop cached OVLSolver instances.

    optvl never unloads its copied libavl.so, so this does not return the
    COMMON-block memory to the OS.
    """
    _AVL_CACHE.clear()
    gc.collect()


def _avl_geometry_text(corners, n_chord, n_span):
    le_r, c_root, le_t, c_tip, refs = _parse_corners(corners)
    f = "{:.15g}".format
    lines = [
        "peer planar wing",
        "0.0                      ! Mach",
        "0 0 0.0                  ! iYsym iZsym Zsym  (no image-method symmetry)",
        f"{f(refs['S_ref'])} {f(refs['c_ref'])} {f(refs['b_ref'])}   ! Sref Cref Bref (full wing)",
        "0.0 0.0 0.0              ! Xref Yref Zref",
        "#",
        "SURFACE",
        "Wing",
        f"{n_chord} 0.0 {n_span} 0.0   ! Nchord Cspace(0=uniform) Nspan Sspace(0=uniform)",
        "YDUPLICATE",
        "0.0",
        "SECTION",
        f"{f(le_r[0])} {f(le_r[1])} {f(le_r[2])} {f(c_root)} 0.0   ! Xle Yle Zle Chord Ainc",
        "SECTION",
        f"{f(le_t[0])} {f(le_t[1])} {f(le_t[2])} {f(c_tip)} 0.0",
        "",
    ]
    return "\n".join(lines)


def avl_solver(geom_text):
    """Cached OVLSolver for this geometry text: (solver, info dict)."""
    if geom_text in _AVL_CACHE:
        return _AVL_CACHE[geom_text]
    from optvl import OVLSolver

    fd, path = tempfile.mkstemp(suffix=".avl", prefix="peer_")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(geom_text)
        # optvl's MExt refuses to load ("tmp directory collision") when the temp
        # dir is already importable, e.g. when cwd == /tmp and '' is on sys.path.
        # Hide such entries while the solver is constructed.
        tmp_real = os.path.realpath(tempfile.gettempdir())
        saved_path = list(sys.path)
        sys.path[:] = [p for p in sys.path if os.path.realpath(p or os.getcwd()) != tmp_real]
        try:
            solver = OVLSolver(geo_file=path)
        finally:
            sys.path[:] = saved_path
    finally:
        os.remove(path)
    entry = (solver, {"first_solve_mem_mb": None, "fresh": True})
    _AVL_CACHE[geom_text] = entry
    return entry


_AVL_CACHE_FLAGS = ("LAIC", "LSRD", "LVEL", "LSOL")


def run_avl(
    corners: Sequence[Sequence[float]],
    n_chord: int,
    n_span: int,
    alpha_deg: float,
) -> dict:
    """Solve the planar wing with AVL (``optvl.OVLSolver``).

    The geometry goes into a temporary .avl file: one SURFACE with
    ``Nchord Cspace Nspan Sspace = n_chord 0.0 n_span 0.0`` (uniform in both
    directions), ``YDUPLICATE 0.0``, two SECTIONs (root, tip) with no airfoil
    (flat plate).  Tip chord 0 is written as 0.0.  AVL accepts it.

    Returns
    -------
    dict with CL (AVL ``CLTOT``, surface integration), CDi (AVL ``CDff``,
    Trefftz plane), CDi_trefftz (same), CDi_nearfield (AVL ``CDi`` / CDITOT),
    CL_trefftz (``CLff``), e (span efficiency), n_unknowns (AVL NVOR, both
    halves), n_strips, time_s (best of 3 ``execute_run()`` with the AIC /
    solution caches cleared each time), time_s_all, time_s_cached (one more
    execute_run() that re-uses the factorised AIC), peak_mem_mb,
    peak_mem_method, n_chord, n_span.
    """
    n_chord, n_span = int(n_chord), int(n_span)
    nvmax, nsmax = 5000, 500
    if 2 * n_chord * n_span > nvmax or 2 * n_span > nsmax:
        raise ValueError(
            f"AVL limits exceeded: 2*n_chord*n_span = {2 * n_chord * n_span} (max {nvmax}), "
            f"2*n_span = {2 * n_span} strips (max {nsmax})"
        )
    solver, info = avl_solver(_avl_geometry_text(corners, n_chord, n_span))
    solver.set_variable("alpha", float(alpha_deg))
    solver.set_variable("beta", 0.0)

    times = []
    for i in range(N_REPEATS):
        for flag in _AVL_CACHE_FLAGS:
            setattr(solver.avl.CASE_L, flag, False)
        measure = info["fresh"] and i == 0
        if measure:
            have_hwm = _reset_hwm()
            rss0, _ = _rss_mb()
        t0 = time.perf_counter()
        solver.execute_run()
        times.append(time.perf_counter() - t0)
        if measure:
            if have_hwm and rss0 is not None:
                info["first_solve_mem_mb"] = _rss_mb()[1] - rss0
            info["fresh"] = False
    t0 = time.perf_counter()
    solver.execute_run()  # caches valid now
    t_cached = time.perf_counter() - t0

    f = solver.get_total_forces()
    mesh = solver.get_mesh_data()
    return {
        "CL": float(f["CL"]),
        "CDi": float(f["CDff"]),
        "CDi_trefftz": float(f["CDff"]),
        "CDi_nearfield": float(f["CDi"]),
        "CL_trefftz": float(f["CLff"]),
        "e": float(f["e"]),
        "n_unknowns": int(mesh["vortices"]),
        "n_strips": int(mesh["strips"]),
        "time_s": min(times),
        "time_s_all": times,
        "time_s_cached": t_cached,
        "peak_mem_mb": info["first_solve_mem_mb"],
        "peak_mem_method": (
            "resource: VmHWM growth (after /proc/self/clear_refs reset) during the first "
            "execute_run() on a fresh OVLSolver; AVL uses static Fortran arrays"
        ),
        "n_chord": n_chord,
        "n_span": n_span,
    }


# --------------------------------------------------------------------------
def peer_versions() -> dict:
    """Versions of the peer codes and of the numerical stack they use."""

    def ver(dist):
        try:
            return importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            return None

    blas = None
    try:
        cfg = np.show_config(mode="dicts")
        b = cfg.get("Build Dependencies", {}).get("blas", {})
        blas = f"{b.get('name')} {b.get('version')}"
    except Exception:  # pragma: no cover - older numpy
        pass
    return {
        "aerosandbox": ver("aerosandbox"),
        "optvl": ver("optvl"),
        "numpy": np.__version__,
        "casadi": ver("casadi"),
        "numpy_blas": blas,
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
    }
