"""Sparse products on fixed patterns: the reduced tangents of the coupled solve.

Every Newton iteration brings its tangent from the nodal dofs to the free ones, T^T K T
(restraints.py), and the lattice's load stiffness through the lattice-node map as well,
(W T)^T K_a (W T), with the lattice factors B (W T) and (W T)^T D beside them. The
matrices' patterns are fixed by the mesh, the restraints and the lattice; only their
values change. A general sparse product finds the output pattern again at every call
(2-3 ms each at 1024 elements, measured). FixedProduct does that once: the output's
entries are a fixed linear map of the input values, kept as one sparse matrix, so a
product is one sparse matrix-vector product onto a fixed CSR pattern.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from .lattice_factors import jacobian_pattern

if TYPE_CHECKING:
    from .aeroelastic import AeroelasticModel


def _pairs(rows: np.ndarray, cols: np.ndarray, L: sp.csr_matrix | None, R: sp.csr_matrix | None):
    """For input entries (rows[t], cols[t]): every output entry (i, j) with the positions
    in L.data and R.data of its weight L[rows[t], i] R[cols[t], j], as (t, i, j, pl, pr)
    arrays (L or R None: the identity, and pl or pr None)."""
    t = np.arange(len(rows))

    def expand(index, M):
        if M is None:
            return np.ones(len(index), np.int64), None
        start = M.indptr[index].astype(np.int64)
        return (M.indptr[index + 1] - start).astype(np.int64), start
    la, sa = expand(rows, L)
    lb, sb = expand(cols, R)
    count = la * lb
    t = np.repeat(t, count)
    local = np.arange(len(t)) - np.repeat(np.cumsum(count) - count, count)
    if L is None:
        i, pl = rows[t].astype(np.int64), None
    else:
        pl = sa[t] + local // lb[t]
        i = L.indices[pl].astype(np.int64)
    if R is None:
        j, pr = cols[t].astype(np.int64), None
    else:
        pr = sb[t] + local % lb[t]
        j = R.indices[pr].astype(np.int64)
    return t, i, j, pl, pr


class FixedProduct:
    """out = sum_k L_k^T X_k R_k (a, b) on one fixed CSR pattern, for inputs X_k given by
    their values at fixed entries (rows_k, cols_k) (duplicates summed, as in COO); L_k,
    R_k sparse maps without stored zeros, or None (the identity). Built once per set of
    patterns; __call__(*values) costs one sparse matrix-vector product per term, and
    reweighted() takes maps of the same patterns with other values (a lattice-node map in
    another flow) at the cost of one gather. Entries that are structurally present but
    zero stay in the pattern, so the output's pattern - and the fill-reducing ordering
    sparse_lu keeps for it - does not change with the values."""

    def __init__(self, shape: tuple[int, int], terms: list[tuple]):
        a, b = shape
        parts = [_pairs(np.asarray(r), np.asarray(c), L, R) for r, c, L, R in terms]
        keys = np.concatenate([i * b + j for _, i, j, _, _ in parts]) if parts else np.zeros(0, np.int64)
        uniq, inverse = _unique(keys)
        self.shape = (a, b)
        self.indices = (uniq % b).astype(np.int32)
        self.indptr = np.searchsorted(uniq // b, np.arange(a + 1)).astype(np.int32)
        self._terms = []            # per term: (n_in, map indptr, map indices, pl, pr) in map order
        start = 0
        for (t, _, _, pl, pr), (r, _, _, _) in zip(parts, terms):
            out = inverse[start:start + len(t)]
            start += len(t)
            # the map (output entry, input entry) in CSR order, by a counting sort on the
            # output entry (coo -> csr) that keeps the input order within a row: a pair
            # occurs once, so the rows come out canonical; the data carry the permutation
            order = sp.csr_matrix((np.arange(len(t), dtype=float), (out, t)), shape=(len(uniq), len(r)))
            perm = order.data.astype(np.int64)
            self._terms.append((len(r), order.indptr, order.indices, None if pl is None else pl[perm],
                                None if pr is None else pr[perm]))
        self.maps = [self._map(k, L, R) for k, (_, _, L, R) in enumerate(terms)]

    def _map(self, k: int, L, R) -> sp.csr_matrix:
        n_in, indptr, t, pl, pr = self._terms[k]
        w = np.ones(len(t))
        if pl is not None:
            w = w * L.data[pl]
        if pr is not None:
            w = w * R.data[pr]
        return sp.csr_matrix((w, t, indptr), shape=(len(self.indices), n_in))

    def reweighted(self, maps: list[tuple]) -> "FixedProduct":
        """The same product with each term's (L, R) replaced by maps of the same patterns."""
        new = object.__new__(FixedProduct)
        new.shape, new.indices, new.indptr, new._terms = self.shape, self.indices, self.indptr, self._terms
        new.maps = [self._map(k, L, R) for k, (L, R) in enumerate(maps)]
        return new

    def __call__(self, *values: np.ndarray | None) -> sp.csr_matrix:
        """The product for each term's input values (None: that term left out)."""
        data = np.zeros(len(self.indices))
        for M, v in zip(self.maps, values):
            if v is not None:
                data += M @ np.asarray(v, float)
        return sp.csr_matrix((data, self.indices, self.indptr), shape=self.shape)


def _unique(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sorted unique keys, index of each key among them): one sort (np.unique's hashing
    and a searchsorted took three times as long at 2e5 keys, measured)."""
    if len(keys) == 0:
        return keys, np.zeros(0, np.int64)
    order = np.argsort(keys)
    ordered = keys[order]
    first = np.empty(len(keys), bool)
    first[0] = True
    first[1:] = ordered[1:] != ordered[:-1]
    inverse = np.empty(len(keys), np.int64)
    inverse[order] = np.cumsum(first) - 1
    return ordered[first], inverse


def pattern_entries(indptr: np.ndarray, indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of a CSR pattern's entries, in its data order."""
    rows = np.repeat(np.arange(len(indptr) - 1), np.diff(indptr))
    return rows, np.asarray(indices)


class ReducedTangents:
    """The reduced parts of one aeroelastic model's tangents, on fixed patterns (k free
    dofs, m lattice elements, T the restraint map, M = W T with W the lattice-node map,
    M = T without one):
        K(K_s, K_a) = T^T K_s T - M^T K_a M    (k, k)
    with K_s on the structure's tangent_pattern and K_a the lattice's load stiffness on
    its element pattern (structure.pattern, lattice nodes); factors() gives B M (m, k) and
    M^T D (k, m) from the lattice factors' values (lattice_factors.jacobian_values). K_s
    alone, K_a alone and their difference share one pattern."""

    def __init__(self, model: "AeroelasticModel", like: "ReducedTangents | None" = None):
        st, lat = model.structure, model.lattice
        T = _restraint_map(st)
        W = lat.dof_map
        self.M = T if W is None else (W @ T).tocsr()
        if like is not None and like.M.shape == self.M.shape and np.array_equal(like.M.indptr, self.M.indptr) \
                and np.array_equal(like.M.indices, self.M.indices):
            self.pattern = like.pattern
            self._K = like._K.reweighted([(T, T), (self.M, self.M)])
            self._B = like._B.reweighted([(None, self.M)])
            self._D = like._D.reweighted([(self.M, None)])
            return
        self.pattern = jacobian_pattern(lat)
        k, m = T.shape[1], lat.n_elements
        tp, ap = st.tangent_pattern, st.pattern
        self._K = FixedProduct((k, k), [(*pattern_entries(tp.indptr, tp.indices), T, T),
                                        (*pattern_entries(ap.indptr, ap.indices), self.M, self.M)])
        self._B = FixedProduct((m, k), [(self.pattern.b_rows, self.pattern.b_cols, None, self.M)])
        self._D = FixedProduct((k, m), [(self.pattern.d_rows, self.pattern.d_cols, self.M, None)])

    def K(self, structural: np.ndarray | None, aero: np.ndarray | None) -> sp.csr_matrix:
        """T^T K_s T - M^T K_a M from the data of K_s and K_a on their patterns (None: absent)."""
        return self._K(structural, None if aero is None else -np.asarray(aero, float))

    def aero(self, aero: np.ndarray) -> sp.csr_matrix:
        """M^T K_a M from the data of K_a."""
        return self._K(None, aero)

    def factors(self, b_values: np.ndarray, d_values: np.ndarray) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """(M^T D, B M) from the factors' values."""
        return self._D(d_values), self._B(b_values)


def _restraint_map(st) -> sp.csr_matrix:
    """T without its stored zeros (a free node's basis block is stored whole)."""
    T = st.restraints.T.tocsr(copy=True)
    T.eliminate_zeros()
    return T


# The ReducedTangents of the last few models, and by structure and lattice-node-map
# pattern the one to reweight: a solve builds its model anew (the lattice-node map follows
# the flow), and finding the patterns again costs about 50 ms at 1024 elements, the weights
# under 2 ms (measured)
_REDUCED: list = []
_REDUCED_KEPT = 4


def patterns_key(model: "AeroelasticModel") -> tuple:
    """What ReducedTangents' patterns depend on: the patterns of the restraint map, of the
    two structural patterns and of the lattice-node map, and the lattice topology, as
    arrays. Models of one case in other flows share them, also when their structures are
    separate objects (an aeroelastic number makes Ed follow the flow's chord)."""
    st, lat = model.structure, model.lattice
    T, W = _restraint_map(st), lat.dof_map
    tp, ap = st.tangent_pattern, st.pattern
    return (T.indptr, T.indices, tp.indptr, tp.indices, ap.indptr, ap.indices, lat.triangles, lat.seg_elem,
            lat.seg_nodes, lat.seg_sign, lat.seg_free, *(() if W is None else (W.indptr, W.indices)))


def _same_key(a: tuple, b: tuple) -> bool:
    return len(a) == len(b) and all(x is y or (x.shape == y.shape and np.array_equal(x, y)) for x, y in zip(a, b))


def reduced_tangents(model: "AeroelasticModel") -> ReducedTangents:
    """The ReducedTangents of a model, built on its first use; for a model whose patterns
    (patterns_key) are those of one seen before, the earlier patterns reweighted."""
    for other, _, rt in _REDUCED:
        if other is model:
            return rt
    key = patterns_key(model)
    like = next((rt for _, other_key, rt in _REDUCED if _same_key(other_key, key)), None)
    rt = ReducedTangents(model, like)
    _REDUCED.insert(0, (model, key, rt))
    del _REDUCED[_REDUCED_KEPT:]
    return rt


def forget() -> None:
    """Drop the kept ReducedTangents (analysis.clear_model_cache)."""
    _REDUCED.clear()


def difference(A: sp.csr_matrix, B: sp.csr_matrix) -> sp.csr_matrix:
    """A - B, on A's pattern when B has the same (ReducedTangents' products): no pattern is
    merged and no entry dropped."""
    if A.shape == B.shape and A.nnz == B.nnz and np.array_equal(A.indptr, B.indptr) \
            and np.array_equal(A.indices, B.indices):
        return sp.csr_matrix((A.data - B.data, A.indices, A.indptr), shape=A.shape)
    return (A - B).tocsr()
