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
factorised before. With the ordering the pattern keeps where each entry of the permuted
matrix sits in A's data, so a factorisation gathers its data instead of permuting and
converting A (2.7 ms of a 15.9 ms factorisation at 1542 dofs, measured). (The first
factorisation used to return the ordering run's own LU,
whose round-off differs: a solve in a fresh process then differed from the same solve
after others, by 1e-14 of the force, and a resumed sweep was not byte-identical.)
"""
from __future__ import annotations

from collections import OrderedDict

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

_OPTIONS = dict(diag_pivot_thresh=0.01, options={"SymmetricMode": True})
_ORDERINGS: OrderedDict = OrderedDict()   # pattern key -> (p, gather, indices, indptr, A's indptr, indices)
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


def _key(A: sp.csr_matrix) -> tuple:
    return A.shape[0], A.nnz, hash(A.indptr.tobytes()), hash(A.indices.tobytes())


def factor(A, single: bool = False) -> TangentLU:
    """Sparse LU of A (sparse, square); RuntimeError as scipy's splu when A is singular.
    single: factorise A in single precision (its solves return float64)."""
    A = sp.csr_matrix(A)
    if not A.has_sorted_indices:
        A = A.sorted_indices()
    key = _key(A)
    hit = _ORDERINGS.get(key)
    # the pattern itself is compared on a hit: a hash collision would gather the wrong entries
    if hit is None or not (np.array_equal(hit[4], A.indptr) and np.array_equal(hit[5], A.indices)):
        hit = (*_ordering(A), A.indptr.copy(), A.indices.copy())
        _ORDERINGS[key] = hit
        if len(_ORDERINGS) > _KEEP:
            _ORDERINGS.popitem(last=False)
    else:
        _ORDERINGS.move_to_end(key)
    p, gather, indices, indptr = hit[:4]
    dtype = np.float32 if single else np.float64
    M = sp.csc_matrix((A.data[gather].astype(dtype), indices, indptr), shape=A.shape)
    return TangentLU(spla.splu(M, permc_spec="NATURAL", **_OPTIONS), p, dtype)


def _ordering(A: sp.csr_matrix) -> tuple:
    """(p, gather, indices, indptr) for A's pattern: the ordering p (SuperLU's on A^T + A),
    and the CSC pattern of A[p][:, p] with the position in A.data of each of its entries,
    so that a factorisation gathers its data instead of permuting A."""
    C = A.tocsc()
    C.sort_indices()
    p = np.argsort(spla.splu(C, permc_spec="MMD_AT_PLUS_A", **_OPTIONS).perm_c)
    # the entries' positions, carried as data (shifted by one: no entry is an exact zero)
    where = sp.csr_matrix((np.arange(1, A.nnz + 1, dtype=float), A.indices, A.indptr), shape=A.shape)
    P = where[p][:, p].tocsc()
    P.sort_indices()
    return p, P.data.astype(np.int64) - 1, P.indices, P.indptr
