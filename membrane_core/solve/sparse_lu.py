"""Sparse LU of the reduced tangents, with the fill-reducing ordering found once per
sparsity pattern.

A tangent's pattern is fixed by the mesh, the restraints and the lattice, while Newton
factorises it at every iteration. SuperLU's minimum-degree ordering on the pattern of
A^T + A (with the diagonal preferred as pivot: the tangent is structurally symmetric) was
about half of each factorisation (measured on the mainsail's 1600-dof tangent: 28.4 ms with
the ordering, 15.1 ms for the same elimination with it given, the fill equal). So the first
factorisation of a pattern keeps its ordering, and every factorisation, the first one
included, factors the symmetrically permuted matrix in that order. The ordering is a
function of the pattern alone, so a result does not depend on which matrices were
factorised before. (The first factorisation used to return the ordering run's own LU,
whose round-off differs: a solve in a fresh process then differed from the same solve
after others, by 1e-14 of the force, and a resumed sweep was not byte-identical.)
"""
from __future__ import annotations

from collections import OrderedDict

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

_OPTIONS = dict(diag_pivot_thresh=0.01, options={"SymmetricMode": True})
_ORDERINGS: OrderedDict = OrderedDict()   # pattern key -> ordering p (A[p][:, p] is factorised)
_KEEP = 16                                # patterns remembered (a rig and its coarse meshes)


class TangentLU:
    """LU factors of A (n, n) as A[p][:, p] = P A P^T. solve(b) takes b (n,) or (n, r) and
    returns float64; `lu` is SuperLU's object for the permuted matrix (its U diagonal and
    permutations give det A's sign: a symmetric permutation leaves the determinant), in
    `dtype` (float32: a preconditioner, aero_tangent.LatticeTangent)."""

    def __init__(self, lu, p: np.ndarray, dtype=np.float64):
        self.lu, self.p, self.dtype = lu, p, np.dtype(dtype)

    def solve(self, b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, float)
        x = np.empty_like(b)
        x[self.p] = self.lu.solve(b[self.p].astype(self.dtype, copy=False))
        return x


def _key(A: sp.csc_matrix) -> tuple:
    return A.shape[0], A.nnz, hash(A.indptr.tobytes()), hash(A.indices.tobytes())


def factor(A, single: bool = False) -> TangentLU:
    """Sparse LU of A (sparse, square); RuntimeError as scipy's splu when A is singular.
    single: factorise A in single precision (its solves return float64)."""
    A = sp.csc_matrix(A)
    A.sort_indices()
    key = _key(A)
    p = _ORDERINGS.get(key)
    if p is None:
        p = np.argsort(spla.splu(A, permc_spec="MMD_AT_PLUS_A", **_OPTIONS).perm_c)
        _ORDERINGS[key] = p
        if len(_ORDERINGS) > _KEEP:
            _ORDERINGS.popitem(last=False)
    else:
        _ORDERINGS.move_to_end(key)
    M = A[p][:, p].tocsc()
    dtype = np.float32 if single else np.float64
    return TangentLU(spla.splu(M.astype(dtype, copy=False), permc_spec="NATURAL", **_OPTIONS), p, dtype)
