"""Total-Lagrangian constant-strain membrane triangles (CST) and sparse assembly.

Per element (reference local frame with orthonormal in-plane axes a1, a2):
  G = dN/dX (3 nodes x 2), fixed by the reference shape (Jackson & Christie 1987, Eq. 1)
  F = sum_i x_i (x) G_i                     (3 x 2) deformation gradient
  E = 1/2 (F^T F - I)                       Green-Lagrange strain, full nonlinear term kept
  S = S(E)                                  2nd-PK stress resultant (materials.py), N/m
  f_i = A0 F S G_i                          internal nodal force (virtual work, paper Eq. 4)
  K_ij = A0 [ (G_i . S G_j) I3  +  B_i^T D B_j ]   geometric + material tangent
with B_i (3 Voigt x 3 xyz) = dE/dx_i:  [F_:1 G_i1, F_:2 G_i2, F_:1 G_i2 + F_:2 G_i1],
so that also f_i = A0 B_i^T S. Everything is batched over elements with stacked matrix
products; no Python loop over elements.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .materials import ElementMaterial, principal_2x2, stress_and_tangent

_DN_DXI = np.array([[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]])  # linear triangle, (3 nodes, 2)


@dataclass(frozen=True, eq=False)
class ReferenceGeometry:
    """Reference element data. triangles (m, 3); frames (m, 3, 2) in-plane orthonormal
    axes a1, a2 as columns; grad (m, 3, 2) shape-function gradients dN_i/dX_alpha, 1/m;
    area (m,) m^2; normal (m, 3) unit."""

    triangles: np.ndarray
    frames: np.ndarray
    grad: np.ndarray
    area: np.ndarray
    normal: np.ndarray


def reference_geometry(nodes: np.ndarray, triangles: np.ndarray) -> ReferenceGeometry:
    """nodes (n, 3) m, triangles (m, 3) -> ReferenceGeometry (computed once)."""
    p = nodes[triangles]
    d1, d2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    a1 = d1 / np.linalg.norm(d1, axis=1, keepdims=True)
    n = np.cross(d1, d2)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    a2 = np.cross(n, a1)
    frames = np.stack([a1, a2], axis=2)
    J0 = np.einsum("mka,mkb->mab", np.stack([d1, d2], 2), frames)  # J0[m, s, alpha] = d_s . a_alpha
    J0 = np.swapaxes(J0, 1, 2)                                      # (m, alpha, s): local coords of d1, d2
    grad = np.einsum("is,msa->mia", _DN_DXI, np.linalg.inv(J0))
    area = 0.5 * np.linalg.det(J0)
    return ReferenceGeometry(triangles=np.asarray(triangles), frames=frames, grad=grad, area=area, normal=n)


def deformation_gradient(ref: ReferenceGeometry, x: np.ndarray) -> np.ndarray:
    """x (n, 3) current positions, m -> F (m, 3, 2)."""
    # summed node by node, in this order: at the reference shape F^T F - I is round-off
    # whose sign picks each element's wrinkling state (materials.py), so the order of the
    # sums decides the states a solve from the unstrained sheet starts in (matmul's differs)
    p, G = x[ref.triangles], ref.grad
    return (p[:, 0, :, None] * G[:, 0, None, :] + p[:, 1, :, None] * G[:, 1, None, :]
            + p[:, 2, :, None] * G[:, 2, None, :])


def green_strain(F: np.ndarray) -> np.ndarray:
    """F (m, 3, 2) -> Green-Lagrange strain, Voigt (m, 3) [E11, E22, 2 E12]."""
    f1, f2 = F[:, :, 0], F[:, :, 1]          # summed in xyz order (see deformation_gradient)
    E = np.empty((len(F), 3))
    E[:, 0] = 0.5 * ((f1[:, 0] * f1[:, 0] + f1[:, 1] * f1[:, 1] + f1[:, 2] * f1[:, 2]) - 1.0)
    E[:, 1] = 0.5 * ((f2[:, 0] * f2[:, 0] + f2[:, 1] * f2[:, 1] + f2[:, 2] * f2[:, 2]) - 1.0)
    E[:, 2] = f1[:, 0] * f2[:, 0] + f1[:, 1] * f2[:, 1] + f1[:, 2] * f2[:, 2]
    return E


def strain_displacement(grad: np.ndarray, F: np.ndarray) -> np.ndarray:
    """B = dE/dx: grad (m, 3, 2) 1/m, F (m, 3, 2) -> (m, 3, 9) 1/m, row v the Voigt strain
    component [E11, E22, 2 E12], column 3 i + k coordinate k of node i."""
    B = np.empty((len(F), 3, 3, 3))                              # (element, voigt, node i, xyz k)
    B[:, 0] = grad[:, :, 0, None] * F[:, None, :, 0]
    B[:, 1] = grad[:, :, 1, None] * F[:, None, :, 1]
    B[:, 2] = grad[:, :, 1, None] * F[:, None, :, 0] + grad[:, :, 0, None] * F[:, None, :, 1]
    return B.reshape(len(F), 3, 9)


def element_dofs(elements: np.ndarray) -> np.ndarray:
    """(m, k) node indices -> (m, 3k) global dof indices (node-major, xyz)."""
    return (3 * elements[:, :, None] + np.arange(3)).reshape(len(elements), 3 * elements.shape[1])


@dataclass(frozen=True, eq=False)
class MembraneResponse:
    """forces (m, 3, 3) N per element node; stiffness (m, 9, 9) N/m or None;
    stress (m, 3) 2nd-PK Voigt N/m; strain (m, 3) Green-Lagrange Voigt; state (m,);
    F (m, 3, 2)."""

    forces: np.ndarray
    stiffness: np.ndarray | None
    stress: np.ndarray
    strain: np.ndarray
    state: np.ndarray
    F: np.ndarray


def membrane_response(ref: ReferenceGeometry, mat: ElementMaterial, x: np.ndarray,
                      tangent: bool = True) -> MembraneResponse:
    """Internal forces and consistent tangent of all elements at positions x (n, 3)."""
    F = deformation_gradient(ref, x)
    E = green_strain(F)
    S, D, state = stress_and_tangent(mat, E)
    A0 = ref.area
    m = len(A0)
    B = strain_displacement(ref.grad, F)
    forces = A0[:, None, None] * (S[:, None, :] @ B).reshape(m, 3, 3)   # A0 B^T S
    K = None
    if tangent:
        G = ref.grad
        K = np.swapaxes(B, 1, 2) @ (D @ B)                       # material part B^T D B
        Kgeo = G @ S[:, [[0, 2], [2, 1]]] @ np.swapaxes(G, 1, 2)   # (m, 3, 3) G_i . S G_j
        blocks = K.reshape(m, 3, 3, 3, 3)                        # (element, node i, xyz, node j, xyz)
        for k in range(3):                                       # geometric part on the xyz diagonal
            blocks[:, :, k, :, k] += Kgeo
        K *= A0[:, None, None]
    return MembraneResponse(forces=forces, stiffness=K, stress=S, strain=E, state=state, F=F)


def principal_stresses(resp: MembraneResponse, ref: ReferenceGeometry):
    """Principal Cauchy stress resultants in the current configuration.

    sigma = F S F^T / J (force per unit *current* width, N/m), J = current/reference area.
    Returns values (m, 2) N/m (major first) and directions (m, 2, 3) unit vectors in the
    current element plane.
    """
    F = resp.F
    S = resp.stress
    g1, g2 = F[:, :, 0], F[:, :, 1]
    t1 = g1 / np.linalg.norm(g1, axis=1, keepdims=True)
    g2p = g2 - np.einsum("mk,mk->m", g2, t1)[:, None] * t1
    t2 = g2p / np.linalg.norm(g2p, axis=1, keepdims=True)
    Q = np.stack([t1, t2], 2)                       # current in-plane orthonormal axes (m, 3, 2)
    f = np.einsum("mka,mkb->mab", Q, F)            # in-plane 2x2 deformation gradient
    J = np.linalg.det(f)
    St = np.stack([np.stack([S[:, 0], S[:, 2]], -1), np.stack([S[:, 2], S[:, 1]], -1)], -2)
    sig = np.einsum("mab,mbc,mdc->mad", f, St, f) / J[:, None, None]
    l1, l2, n1, n2 = principal_2x2(np.stack([sig[:, 0, 0], sig[:, 1, 1], sig[:, 0, 1]], 1), 1.0)
    dirs = np.stack([np.einsum("mka,ma->mk", Q, n1), np.einsum("mka,ma->mk", Q, n2)], 1)
    return np.stack([l1, l2], 1), dirs


def principal_strains(strain: np.ndarray) -> np.ndarray:
    """Voigt Green strain (m, 3) -> principal values (m, 2), major first."""
    e1, e2, _, _ = principal_2x2(strain, 2.0)
    return np.stack([e1, e2], 1)


# --------------------------------------------------------------------------- assembly

@dataclass(frozen=True, eq=False)
class SparsePattern:
    """CSR pattern of element blocks, built once; assemble() only refills the data.

    n: matrix size. index: (sum of block entries,) position of every COO entry in the
    CSR data array. indices, indptr: CSR structure. constant: (nnz,) data of a fixed
    matrix added to every assembled one (from_blocks' `constant`), or None.
    """

    n: int
    index: np.ndarray
    indices: np.ndarray
    indptr: np.ndarray
    constant: np.ndarray | None = None

    @classmethod
    def from_blocks(cls, dofs: list[np.ndarray], n: int, constant: sp.spmatrix | None = None) -> "SparsePattern":
        """dofs: list of (m_g, k_g) dof index arrays, one per element group; constant: an
        (n, n) sparse matrix to add to every assembled matrix (its entries join the pattern)."""
        keys = [((d[:, :, None].astype(np.int64) * n) + d[:, None, :]).ravel() for d in dofs]
        if constant is not None:
            constant = constant.tocoo()
            keys.append(constant.row.astype(np.int64) * n + constant.col)
        keys = np.concatenate(keys) if keys else np.zeros(0, np.int64)
        uniq, inverse = np.unique(keys, return_inverse=True)
        rows, cols = uniq // n, uniq % n
        indptr = np.searchsorted(rows, np.arange(n + 1)).astype(np.int64)
        index = inverse.ravel()
        fixed = None
        if constant is not None:
            index, tail = index[:len(index) - constant.nnz], index[len(index) - constant.nnz:]
            fixed = np.bincount(tail, weights=constant.data, minlength=len(uniq))
        return cls(n=n, index=index, indices=cols.astype(np.int64), indptr=indptr, constant=fixed)

    def assemble(self, blocks: list[np.ndarray]) -> sp.csr_matrix:
        """blocks: list of (m_g, k_g, k_g) element matrices in the order of from_blocks."""
        return self.matrix(self.values(blocks))

    def matrix(self, data: np.ndarray) -> sp.csr_matrix:
        """The (n, n) CSR matrix of this pattern with the data array (nnz,) of values()."""
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))

    def values(self, blocks: list[np.ndarray]) -> np.ndarray:
        """The data array (nnz,) of assemble(blocks), in the order of `indices`."""
        vals = np.concatenate([b.ravel() for b in blocks]) if blocks else np.zeros(0)
        data = np.bincount(self.index, weights=vals, minlength=len(self.indices))
        if self.constant is not None:
            data += self.constant
        return data


def assemble_vector(dofs: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """Scatter-add element vectors values (m, k) at dofs (m, k) into an (n,) vector."""
    return np.bincount(dofs.ravel(), weights=values.ravel(), minlength=n)
