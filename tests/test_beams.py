"""Battens as rotation-free beams (structure/beams.py): tangent against finite
differences, rigid-motion invariance, and the cantilever benchmarks (small deflection and
the large-rotation elastica)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.sparse.linalg as spla
from scipy.optimize import brentq
from scipy.special import ellipe, ellipeinc, ellipk, ellipkinc

from finite_differences import fd_jacobian
from membrane_core.structure.beams import bending_moments, beam_terms, make_beams
from membrane_core.structure.membrane import SparsePattern, element_dofs


def batten_tangent(beams, x):
    """beam_terms' force (3n,) and its element blocks assembled into the (3n, 3n) CSR tangent."""
    f, blocks = beam_terms(beams, x)
    pattern = SparsePattern.from_blocks([element_dofs(beams.triples), element_dofs(beams.bars)], x.size)
    return f, pattern.assemble(list(blocks))


def wavy_line(n=7, seed=0):
    rng = np.random.default_rng(seed)
    x = np.stack([np.linspace(0, 1.2, n), 0.15 * np.sin(np.linspace(0, 3, n)), 0.05 * rng.standard_normal(n)], 1)
    return x


@pytest.mark.parametrize("prebent", [False, True])
def test_tangent_matches_finite_differences(prebent):
    """A 7-node batten (bent reference when prebent, so phi0 > 0), displaced randomly by
    large amounts: K against central differences of the force, relative error < 1e-6."""
    x_ref = wavy_line() if prebent else np.stack([np.linspace(0, 1.2, 7), np.zeros(7), np.zeros(7)], 1)
    beams = make_beams(x_ref, [("b", np.arange(7), 3.0, 50.0)])
    rng = np.random.default_rng(1)
    x = x_ref + 0.08 * rng.standard_normal(x_ref.shape)
    f, K = batten_tangent(beams, x)
    J = fd_jacobian(lambda y: beam_terms(beams, y, tangent=False)[0], x, 1e-6)
    assert np.abs(K.toarray() - J).max() < 1e-6 * np.abs(J).max()
    assert np.abs(K.toarray() - K.toarray().T).max() < 1e-10 * np.abs(J).max()     # a potential: symmetric


def test_force_is_the_gradient_of_the_bending_energy():
    """f = dE/dx: the work of f on a small displacement equals the change of E (E = k (1 -
    cos(phi - phi0)) summed, computed here from the angles)."""
    x_ref = wavy_line(9, 4)
    beams = make_beams(x_ref, [("b", np.arange(9), 2.0, 0.0)])

    def energy(y):
        from membrane_core.structure.beams import bending_response
        phi = bending_response(beams, y, tangent=False)[2]
        return float((beams.k * (1 - np.cos(phi - beams.phi0))).sum())
    rng = np.random.default_rng(2)
    x = x_ref + 0.05 * rng.standard_normal(x_ref.shape)
    dx = 1e-6 * rng.standard_normal(x.shape)
    f = beam_terms(beams, x, tangent=False)[0]
    assert (energy(x + dx) - energy(x - dx)) / 2 == pytest.approx(float(f @ dx.ravel()), rel=1e-6)


def test_rigid_motion_costs_nothing():
    """A large rotation plus a translation of a pre-bent batten: zero force (to rounding)."""
    x_ref = wavy_line()
    beams = make_beams(x_ref, [("b", np.arange(7), 3.0, 50.0)])
    a = 1.1
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]) @ \
        np.array([[1, 0, 0], [0, np.cos(0.7), -np.sin(0.7)], [0, np.sin(0.7), np.cos(0.7)]])
    f = beam_terms(beams, x_ref @ R.T + [3.0, -1.0, 2.0], tangent=False)[0]
    assert np.abs(f).max() < 1e-10


def cantilever(alpha: float, n: int = 80, steps: int = 10):
    """A cantilever of length L = 1 m, EI = 1 N.m^2, clamped at x = 0 (nodes at -h and 0
    fixed), loaded by a dead vertical tip force P = alpha EI / L^2 (-z), nearly
    inextensible (EA = 1e5 N: axial strain P / EA <= 5e-5). Returns the tip's (horizontal, vertical) deflection / L."""
    h = 1.0 / n
    x_ref = np.stack([np.arange(-1, n + 1) * h, np.zeros(n + 2), np.zeros(n + 2)], 1)
    beams = make_beams(x_ref, [("cantilever", np.arange(n + 2), 1.0, 1e5)])
    # the clamp node is one-sided: its turning angle (fixed ghost segment to the first
    # segment, whose direction is the slope at h/2) is kappa h / 2, over the half cell
    # [0, h/2]: E = EI (2 phi / h)^2 (h / 2) / 2 = 2 (EI / h) phi^2 / 2, twice an interior
    # node's stiffness (with the interior value the clamp is too soft: +1.5 h / L)
    k = beams.k.copy()
    k[0] *= 2.0
    beams = dataclasses.replace(beams, k=k)
    free = np.arange(6, 3 * (n + 2))
    x = x_ref.copy()
    for lam in np.linspace(0, 1, steps + 1)[1:]:
        load = np.zeros(3 * (n + 2))
        load[-1] = -lam * alpha
        for _ in range(50):
            f, K = batten_tangent(beams, x)
            r = (f - load)[free]
            du = spla.spsolve(K.tocsr()[free][:, free].tocsc(), -r)
            x.ravel()[free] += du
            if np.abs(du).max() < 1e-12:       # quadratic convergence reaches round-off in a few steps
                break
        else:
            raise AssertionError("Newton did not converge")
    tip = x[-1]
    return 1.0 - tip[0], -tip[2], beams, x


def elastica(alpha: float) -> tuple[float, float]:
    """The inextensible cantilever under a dead tip load P, alpha = P L^2 / EI: horizontal
    and vertical tip deflection / L from the elliptic-integral solution (Bisshopp & Drucker,
    Q. Appl. Math. 3, 1945; Timoshenko & Gere, Theory of Elastic Stability, 1961, sec. 2.7):
    sqrt(alpha) = K(k) - F(phi1, k), k^2 = (1 + sin theta0) / 2, sin phi1 = 1 / (sqrt 2 k);
    x_tip / L = sqrt(2 sin theta0 / alpha), delta_v / L = 1 - 2 (E(k) - E(phi1, k)) / sqrt(alpha)."""
    def tip_angle(t0):
        m = (1 + np.sin(t0)) / 2
        return ellipk(m) - ellipkinc(np.arcsin(1 / np.sqrt(2 * m)), m) - np.sqrt(alpha)
    t0 = brentq(tip_angle, 1e-9, np.pi / 2 - 1e-9)
    m = (1 + np.sin(t0)) / 2
    phi1 = np.arcsin(1 / np.sqrt(2 * m))
    return 1 - np.sqrt(2 * np.sin(t0) / alpha), 1 - 2 * (ellipe(m) - ellipeinc(phi1, m)) / np.sqrt(alpha)


def test_elastica_reference_reproduces_bisshopp_and_drucker():
    """alpha = 1: delta_v / L = 0.30172, delta_h / L = 0.05643 (Bisshopp & Drucker 1945)."""
    dh, dv = elastica(1.0)
    assert dv == pytest.approx(0.30172, abs=1e-5) and dh == pytest.approx(0.05643, abs=1e-5)


def test_cantilever_small_deflection_is_PL3_over_3EI():
    """alpha = 0.01: tip deflection P L^3 / (3 EI) = alpha / 3 (Euler-Bernoulli), within 1 %;
    the root bending moment is P L (within 1 %)."""
    dh, dv, beams, x = cantilever(0.01, steps=1)
    assert dv == pytest.approx(0.01 / 3, rel=0.01)
    assert bending_moments(beams, x)["cantilever"] == pytest.approx(0.01, rel=0.01)


@pytest.mark.parametrize("alpha", [1.0, 5.0])
def test_large_rotation_cantilever_matches_the_elastica(alpha):
    """Tip deflections within 1 % of the elliptic-integral elastica (tip rotations 26 deg
    and 70 deg)."""
    dh, dv, _, _ = cantilever(alpha)
    ref_h, ref_v = elastica(alpha)
    assert dv == pytest.approx(ref_v, rel=0.01)
    assert dh == pytest.approx(ref_h, rel=0.01)
