"""Tangents of the coupled residual (solve/coupled.py): the derivative of the vortex-lattice
loads with respect to the node positions (the lattice part's sparse factors D and B in
lattice_factors.py), and the reduced `full` tangent kept in its sparse parts and solved by
preconditioned GMRES (docs/coupled.md "The three tangents").

Shapes: n mesh nodes, m lattice elements, s lattice segments, k free dofs. `model` is a
aeroelastic.AeroelasticModel (lattice, onset, rho), `sol` the vlm.VLMSolution on the shape.
"""
from __future__ import annotations

import logging
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg  # noqa: F401  (sp.linalg.splu, gmres)

from ..aero import vlm
from ..aero.kernels import dense_threads, lu_factor
from . import sparse_lu
from .fgmres import fgmres
from .lattice_factors import lattice_jacobian_factors
from ..structure.loads import pressure_forces, skew
from ..structure.model import StructuralModel

if TYPE_CHECKING:
    from .aeroelastic import AeroelasticModel

log = logging.getLogger(__name__)


def aero_jacobian_lattice_part(model: "AeroelasticModel", x: np.ndarray, sol: vlm.VLMSolution,
                               T: sp.spmatrix | None = None) -> np.ndarray:
    """D A^-1 B (3n, 3n), N/m: change of the nodal lattice loads through the loop strengths
    as the element normals turn (midpoint velocities frozen, dA/dx omitted). With the
    restraint map T (3n, k): T^T D A^-1 B T (k, k), the products taken on the sparse
    factors (T^T D and B T) so that only one sparse-times-dense product is formed."""
    D, B = lattice_jacobian_factors(model, x, sol, T)
    return D @ scipy.linalg.lu_solve(sol.factors, B.toarray(), check_finite=False)


def lattice_load_stiffness(model: "AeroelasticModel", x: np.ndarray, sol: vlm.VLMSolution) -> np.ndarray:
    """(m, 9, 9) N/m: exact derivative of the nodal lattice loads with respect to the
    element's own lattice-node positions at frozen loop strengths and midpoint velocities
    (the quarter-chord lattice's suction correction is frozen as well).

    Element e's normal force P_e = sum_s w_s gamma_s (g_s . n_e), g_s = rho V_s x l_s, acts
    as P_e n_e / 3 on each node; free segments add half their in-plane force
    (I - n n^T) gamma_s g_s to each end node. Every segment's nodes are nodes of its
    element, so the derivative is element-local (unlike a follower pressure, the force of
    an element does not grow with its area)."""
    lat = model.lattice
    tri = lat.triangles
    m = lat.n_elements
    xv = sol.lattice_nodes
    p = xv[tri]
    nrm, area = sol.normals, sol.areas
    sides = [p[:, 2] - p[:, 1], p[:, 0] - p[:, 2], p[:, 1] - p[:, 0]]
    # (I - n n^T) [e]x = [e]x - n (n x e)^T, since n . (e x u) = (n x e) . u
    dn = np.concatenate([skew(e) - nrm[:, :, None] * np.cross(nrm, e)[:, None, :] for e in sides],
                        axis=2) / (2.0 * area)[:, None, None]                     # (m, 3, 9)
    a, b = xv[lat.seg_nodes[:, 0]], xv[lat.seg_nodes[:, 1]]
    rho = model.rho
    g = rho * np.cross(sol.midpoint_velocity, b - a)                              # (s, 3)
    gv = rho * skew(sol.midpoint_velocity)                                       # dg/dl (s, 3, 3)
    share = np.where(lat.seg_free, 1.0, 0.5)
    dP = np.zeros((m, 9))
    K = np.zeros((m, 9, 9))
    for k in range(2):
        e = lat.seg_elem[:, k]
        s = np.flatnonzero(e >= 0)
        e = e[s]
        gam = sol.segment_strength[s]
        # local positions of the segment's end nodes within element e
        la = np.argmax(tri[e] == lat.seg_nodes[s, 0][:, None], axis=1)
        lb = np.argmax(tri[e] == lat.seg_nodes[s, 1][:, None], axis=1)
        # d(gamma g_s)/dx_e (len(s), 3, 9): gamma dg/dl on the columns of node lb, minus on la's
        ends = (np.arange(3) == lb[:, None]).astype(float) - (np.arange(3) == la[:, None])
        dF = ((gam[:, None, None] * gv[s])[:, :, None, :] * ends[:, None, :, None]).reshape(len(s), 3, 9)
        F = gam[:, None] * g[s]
        ne, dne = nrm[e], dn[e]
        w = share[s]
        contrib = w[:, None] * (np.einsum("si,sij->sj", ne, dF) + np.einsum("si,sij->sj", F, dne))
        dP += np.bincount((9 * e[:, None] + np.arange(9)).ravel(), weights=contrib.ravel(),
                          minlength=9 * m).reshape(m, 9)
        free = lat.seg_free[s]
        if free.any():
            fs = np.flatnonzero(free)
            Fn = np.einsum("si,si->s", F[fs], ne[fs])
            dFn = np.einsum("si,sij->sj", ne[fs], dF[fs]) + np.einsum("si,sij->sj", F[fs], dne[fs])
            dh = (dF[fs] - ne[fs][:, :, None] * dFn[:, None, :] - Fn[:, None, None] * dne[fs])
            cell = []                                  # flat positions in K of 0.5 dh's rows
            for loc in (la[fs], lb[fs]):
                for c in range(3):
                    cell.append(81 * e[fs][:, None] + 9 * (3 * loc + c)[:, None] + np.arange(9))
            half = (0.5 * dh).transpose(1, 0, 2).ravel()        # in the order (c, segment, column)
            K += np.bincount(np.concatenate(cell).ravel(), weights=np.concatenate([half, half]),
                             minlength=81 * m).reshape(m, 9, 9)
    P = sol.pressure_jump * area
    block = (nrm[:, :, None] * dP[:, None, :] + P[:, None, None] * dn) / 3.0      # (m, 3, 9)
    for i in range(3):
        K[:, 3 * i:3 * i + 3, :] += block
    return K


def aero_load_stiffness(model: "AeroelasticModel", st: StructuralModel, sol: vlm.VLMSolution, lam: float,
                        kind: str) -> sp.csr_matrix:
    """(3n, 3n) N/m: derivative of the mesh nodal lattice loads at frozen loop strengths,
    'follower' (the pressure turning with the element) or 'full' (lattice_load_stiffness),
    taken on the lattice nodes and brought to the mesh as W^T K W."""
    K = st.pattern.matrix(aero_load_values(model, st, sol, lam, kind))
    W = model.lattice.dof_map
    return K if W is None else (W.T @ K @ W).tocsr()


def aero_load_values(model: "AeroelasticModel", st: StructuralModel, sol: vlm.VLMSolution, lam: float,
                     kind: str) -> np.ndarray:
    """The load stiffness of aero_load_stiffness on the lattice nodes, before W: its data
    on the structure's element pattern (st.pattern)."""
    if kind == "full":
        Kp = lam * lattice_load_stiffness(model, sol.lattice_nodes, sol)
    else:
        _, Kp = pressure_forces(st.mesh.triangles, sol.lattice_nodes, lam * sol.pressure_jump, tangent=True)
    return st.pattern.values([Kp, np.zeros((st.cables.n_elements, 6, 6))])


class LatticeTangent:
    """The reduced 'full' tangent J = K - D A^-1 B (k, k), N/m, kept in its parts: K the
    sparse structural and load stiffness, D (k, m) and B (m, k) the sparse lattice factors
    (D scaled by the load factor), A the influence matrix by its LU factors.

    newton() calls factor(shift). With no shift (plain Newton) the step solves J by GMRES,
    right-preconditioned by the sparse LU of K: a product with J costs two sparse products
    and one triangular solve with A's factors, O(m^2), where forming J costs the m x k
    solve A^-1 B and a dense LU of J, O(m^2 k + k^3). The Krylov solve must reach its
    tolerance (KRYLOV_RTOL, or the looser inexact-Newton one newton() sets through
    forcing()) on J itself (the true linear residual), else - and whenever a shift is
    asked for (pseudo-transient steps) or K is singular - the step falls back to the
    dense J, the same matrix and LU as before. Newton's convergence test stays on the
    true nonlinear residual either way."""

    KRYLOV_RTOL = 1e-11
    KRYLOV_MAXITER = 120
    # inexact Newton (Dembo, Eisenstat & Steihaug, SIAM J. Numer. Anal. 19, 1982): a step's
    # linear residual need only be a fraction eta of the nonlinear one, and eta = O(||r||)
    # keeps Newton's quadratic convergence. newton() sets eta = min(FORCING_MAX,
    # FORCING_FACTOR ||r|| / f_ref), never below KRYLOV_RTOL (forcing). Measured on the
    # built-in mainsail, alternated with KRYLOV_RTOL throughout: from flat at 1024 elements
    # 262 -> 124 Krylov iterations, 1.65-1.68 -> 1.45 s; at 4096 elements 301 -> 133,
    # 24.0 -> 21.8 s; a warm +-1 deg step 46 -> 23 (1024) and 63 -> 25 (4096) iterations;
    # the same Newton iterations, forces within 2e-11, the smallest eigenvalue within 5e-10.
    # FORCING_MAX 1e-4 cost the 100-element mainsail one Newton step more than the dense
    # solve (21 against 20); 1e-5 does not.
    FORCING_MAX = 1e-5
    FORCING_FACTOR = 1e-2
    SINGLE_RTOL = 1e-6    # matvec: single-precision solves with A's LU only for Krylov tolerances this loose

    REUSE_MAXITER = 30   # Krylov iterations allowed with a reused preconditioner before K's own LU
    # K's sparse LU, the preconditioner, in single precision from this many dofs; its solves
    # return float64, and the Krylov solve is then flexible GMRES (fgmres.py), on J in
    # double precision. Measured on the built-in mainsail from flat, alternated in one
    # process (the fine mesh's LUs and Krylov solves, double -> single precision): 640 dofs
    # 0.10-0.11 -> 0.09 s and 0.07-0.08 -> 0.06 s, solve 0.45-0.48 -> 0.43-0.44 s; 1600 dofs
    # 0.35-0.37 -> 0.28-0.29 s and 0.19-0.21 -> 0.15 s, solve 1.27-1.40 -> 1.16-1.19 s;
    # 2464 dofs 0.70-0.74 -> 0.54-0.63 s, solve 2.58-2.68 -> 2.24-2.46 s; 6241 dofs (26
    # LUs) 5.95 -> 3.71 s, solve 18.8 -> 14.8 s; the same Krylov iterations at every size.
    # Below a few hundred dofs the gain is nil (236 dofs: 0.20-0.21 s both ways).
    SINGLE_LU_MIN_DOFS = 500

    def __init__(self, K: sp.csr_matrix, D: sp.csr_matrix, B: sp.csr_matrix, factors: tuple,
                 aic: np.ndarray | None = None, reuse: dict | None = None):
        self.K, self.D, self.B, self.factors, self.aic = K, D, B, factors, aic
        self.reuse = reuse      # {"lu": TangentLU of an earlier K of this pattern, "allow": bool}
        self.shape = K.shape
        self._dense = None
        self.krylov_iterations = 0
        self.rtol = self.KRYLOV_RTOL

    def forcing(self, relative_residual: float) -> None:
        """The Krylov tolerance of the next factor()'s solves for a Newton step at this
        relative nonlinear residual ||r|| / f_ref (class comment above)."""
        eta = self.FORCING_FACTOR * float(relative_residual)
        self.rtol = max(self.KRYLOV_RTOL, min(self.FORCING_MAX, eta)) if np.isfinite(eta) else self.KRYLOV_RTOL

    def matvec(self, v: np.ndarray) -> np.ndarray:
        """J v. The triangular solve with A's factors is in single precision when they
        offer it (vlm.Factors.single) and the Krylov tolerance is at least SINGLE_RTOL: it
        reads half the memory, the Krylov steps' main cost at thousands of panels, and its
        relative error (1e-8-1e-7 of J v, measured) is far below that of the earlier shape's
        A^-1 the iterations already accept (up to REFINE_FIRST = 1e-2, in aeroelastic.py) and
        of the tangent itself. Below SINGLE_RTOL (the last, tightest steps) that rounding
        would stall GMRES short of its tolerance and send the step to the dense tangent, so
        the solve is in double precision there, as are the stability test's dense J
        (toarray) and the convergence test."""
        Bv = self.B @ v
        single = self._single_factors()
        if single is not None and self.rtol >= self.SINGLE_RTOL:
            x = scipy.linalg.lu_solve(single, Bv.astype(np.float32), check_finite=False)
        else:
            x = scipy.linalg.lu_solve(self.factors, Bv, check_finite=False)
        return self.K @ v - self.D @ x

    DENSE_BLOCK = 512   # columns of D (A^-1 B) formed at a time in toarray

    def toarray(self) -> np.ndarray:
        """J dense (k, k), Fortran-ordered (the order LAPACK factors in): the m x k solve
        A^-1 B (on two BLAS threads when large, kernels.dense_threads) in B's own dense copy,
        then K - D (A^-1 B) formed in place, DENSE_BLOCK columns at a time, so that besides
        J and A^-1 B no further k x k array is held."""
        if self._dense is None:
            self._dense = self._formed(self.factors, np.float64)
        return self._dense

    def toarray_single(self) -> np.ndarray | None:
        """J (k, k) in single precision, Fortran-ordered, formed as toarray() does but with
        A's single-precision LU (vlm.Factors.single) and float32 arrays throughout: half the
        memory and about half the time of the double-precision J (the stability test's
        large-mesh path, stability.SINGLE_MIN_DOFS). None when the factors offer no single
        copy (pivots spread beyond vlm.SINGLE_PIVOT_RATIO). Not cached."""
        single = self._single_factors()
        return None if single is None else self._formed(single, np.float32)

    def _single_factors(self):
        """A's single-precision LU (vlm.Factors.single), or None."""
        return self.factors.single() if hasattr(self.factors, "single") else None

    def _formed(self, factors, dtype) -> np.ndarray:
        """K - D A^-1 B in `dtype` with A's LU `factors` of that precision (toarray)."""
        m, k = self.B.shape
        with dense_threads(float(m) * m * k):
            X = scipy.linalg.lu_solve(factors, self.B.astype(dtype, copy=False).toarray(order="F"),
                                      check_finite=False, overwrite_b=True)
        J = self.K.astype(dtype, copy=False).toarray(order="F")
        D = self.D.astype(dtype, copy=False)
        for c in range(0, k, self.DENSE_BLOCK):
            J[:, c:c + self.DENSE_BLOCK] -= D @ X[:, c:c + self.DENSE_BLOCK]
        return J

    def __array__(self, dtype=None, copy=None):
        return self.toarray() if dtype is None else self.toarray().astype(dtype)

    def diagonal(self) -> np.ndarray:
        return np.diag(self.toarray())

    def woodbury(self, shift: float = 0.0):
        """(solve, determinant_sign) of J - shift I without forming J (needs the influence
        matrix A itself, `aic`). With K_s = K - shift I (sparse) and the capacitance
        C = A - B K_s^-1 D (m, m):
            (J - shift I)^-1 = K_s^-1 + K_s^-1 D C^-1 B K_s^-1,
            det(J - shift I) = det K_s det C / det A.
        Cost: m sparse solves with K_s's LU and one m x m LU, against A^-1 B (k right-hand
        sides) and a k x k LU for the dense J; one solve is O(m^2). RuntimeError when K_s or
        C is singular (the caller then uses the dense J)."""
        from .stability import _det_sign_sparse
        if self.aic is None:
            raise RuntimeError("the influence matrix is not kept")
        n = self.shape[0]
        Ks = (self.K - shift * sp.identity(n, format="csr")).tocsc() if shift else self.K.tocsc()
        lu = sparse_lu.factor(Ks)
        KD = lu.solve(self.D.toarray())                                           # (k, m)
        C = self.aic - self.B @ KD
        c_lu = lu_factor(C, overwrite_a=True)
        if not np.all(np.isfinite(c_lu[0])):
            raise RuntimeError("the capacitance matrix is singular")

        def dense_sign(f) -> int:
            d = np.diag(f[0])
            return int((-1) ** np.sum(f[1] != np.arange(len(d))) * np.prod(np.sign(d)))
        sign = _det_sign_sparse(lu.lu) * dense_sign(c_lu) * dense_sign(self.factors)

        def solve(b: np.ndarray) -> np.ndarray:
            y = lu.solve(b)
            return y + KD @ scipy.linalg.lu_solve(c_lu, self.B @ y, check_finite=False)
        return solve, int(sign)

    @property
    def sparse_part(self) -> sp.csr_matrix:
        """K: newton() scales a pseudo-transient shift by its diagonal. The lattice part
        changes the mean |diagonal| by at most 3.2e-6 on the mainsail (measured at 1024 and
        1600 elements), and forming it costs the dense tangent."""
        return self.K

    def factor(self, shift: float):
        """solve(b) -> (J + shift I)^-1 b by GMRES preconditioned with the sparse LU of
        K + shift I (a shift: pseudo-transient steps); newton._Singular when J + shift I is
        singular (one found only after GMRES failed gives a non-finite step, which newton
        reports). The dense J + shift I and its LU when K + shift I does not factor or GMRES
        does not converge.

        With `reuse` allowed (and no shift), the sparse LU of an earlier K of the same
        pattern preconditions GMRES instead (no LU of this K), for at most REUSE_MAXITER
        iterations; K's own LU is made only if that does not converge. The frozen-lattice
        solve allows it in its tail, where K changes by micrometres of shape (lagged.py).
        The Krylov solve is on this J either way."""
        from .newton import _factor, _Singular
        n = self.shape[0]
        reuse = self.reuse
        old = reuse.get("lu") if reuse is not None and reuse.get("allow") and not shift else None
        if old is not None and tuple(old.lu.shape) != tuple(self.shape):
            old = None
        P = (self.K + shift * sp.identity(n, format="csr")) if shift else self.K
        lu = None
        if old is None:
            try:
                lu = self._own_lu(P)
            except RuntimeError:
                return _factor(self.toarray(), shift)
        dense_solve = None

        def solve(b: np.ndarray) -> np.ndarray:
            nonlocal dense_solve, lu
            if dense_solve is None:
                if lu is None:
                    x = self._krylov(old, b, shift, limit=self.REUSE_MAXITER)
                    if x is not None:
                        return x
                    lu = self._own_lu_or_false(P)
                while lu is not False:
                    x = self._krylov(lu, b, shift)
                    if x is not None:
                        return x
                    # a single-precision LU that did not do: K's double-precision one before the dense J
                    lu = self._own_lu_or_false(P, single=False) if lu.dtype != np.float64 else False
                try:
                    dense_solve = _factor(self.toarray(), shift)
                except _Singular:
                    dense_solve = lambda b: np.full(len(b), np.nan)  # noqa: E731
            return dense_solve(b)
        return solve

    def _own_lu(self, P, single: bool | None = None):
        """The sparse LU of P (RuntimeError when singular), kept for later tangents when
        `reuse` asks for it; in single precision from SINGLE_LU_MIN_DOFS dofs (single None)."""
        single = self.shape[0] >= self.SINGLE_LU_MIN_DOFS if single is None else single
        try:
            lu = sparse_lu.factor(P, single=single)
        except RuntimeError:
            if not single:
                raise
            lu = sparse_lu.factor(P)
        if self.reuse is not None and P is self.K:
            self.reuse["lu"] = lu
        return lu

    def _own_lu_or_false(self, P, single: bool | None = None):
        try:
            return self._own_lu(P, single)
        except RuntimeError:
            return False

    def _krylov(self, lu, b: np.ndarray, shift: float = 0.0, limit: int | None = None) -> np.ndarray | None:
        """GMRES on J_s P^-1 y = b, x = P^-1 y (J_s = J + shift I, P = K + shift I): the
        residual GMRES minimises is J_s's own; flexible GMRES when P's LU is in single
        precision. limit: Krylov iterations (KRYLOV_MAXITER). None when the true residual
        misses the tolerance."""
        n = self.shape[0]
        bnorm = float(np.linalg.norm(b))
        if bnorm == 0.0:
            return np.zeros(n)

        def shifted(v):
            return self.matvec(v) + shift * v if shift else self.matvec(v)
        limit = limit or self.KRYLOV_MAXITER
        if lu.dtype != np.float64:
            # a single-precision P: flexible GMRES, whose x is built from the P^-1 v it used
            # (fgmres.py), so the rounding of P's solves does not hide in x
            x, count = fgmres(shifted, lu.solve, b, self.rtol, limit)
        else:
            op = sp.linalg.LinearOperator((n, n), matvec=lambda y: shifted(lu.solve(y)), dtype=float)
            counter = [0]

            def callback(_):
                counter[0] += 1
            y, _ = sp.linalg.gmres(op, b, rtol=self.rtol, atol=0.0, restart=limit, maxiter=1,
                                   callback=callback, callback_type="pr_norm")
            x, count = lu.solve(y), counter[0]
        self.krylov_iterations += count
        if not np.all(np.isfinite(x)):
            return None
        if np.linalg.norm(shifted(x) - b) > 1e2 * self.rtol * bnorm:
            log.debug("Krylov step did not converge in %d iterations; dense tangent", count)
            return None
        return x
