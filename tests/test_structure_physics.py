"""Structural physics against outside references (each reference is named beside its test)."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq
from scipy.spatial import Delaunay

from membrane_core.io.case_schema import RestraintSpec, SolverSpec
from membrane_core.structure.materials import WRINKLED, Isotropic, element_material
from membrane_core.structure.membrane import membrane_response, reference_geometry
from membrane_core.io.mesh import planform, validate
from membrane_core.solve.newton import newton
from membrane_core.structure.equilibrium import reduced_residual
from membrane_core.structure.model import build_model
from membrane_core.solve.structural import solve_structure

SQUARE = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]


def rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def distorted_square(n, seed=3):
    mesh = planform(SQUARE, [n, n], layout="structured")
    X = mesh.nodes.copy()
    inner = np.setdiff1d(np.arange(len(X)), mesh.boundary_nodes)
    X[inner, :2] += 0.25 / n * np.random.default_rng(seed).uniform(-1, 1, (len(inner), 2))
    return X, mesh.triangles, inner


# ---------------------------------------------------------------- invariance and patch tests

def test_rigid_motion_gives_zero_internal_force():
    """Green strain is invariant under rigid motion: E = 0, so f_int = 0 (to round-off)."""
    X, tri, _ = distorted_square(4)
    ref = reference_geometry(X, tri)
    mat = element_material(Isotropic(Ed=1e3, nu=0.3, wrinkling=False), ref.frames)
    x = X @ rotation([1, -2, 0.5], 1.1).T + np.array([3.0, -1.0, 2.0])
    resp = membrane_response(ref, mat, x)
    assert np.abs(resp.strain).max() < 1e-14
    assert np.abs(resp.forces).max() < 1e-12 * 1e3


def test_patch_of_distorted_elements_reproduces_uniform_stress():
    """Patch test (Irons & Razzaque 1972): a homogeneous deformation x = A X of a distorted
    mesh gives the exact strain E = (A^T A - I)/2 and stress S = C E in every element and
    zero net force at every interior node."""
    X, tri, inner = distorted_square(5)
    ref = reference_geometry(X, tri)
    Ed, nu = 1e3, 0.3
    mat = element_material(Isotropic(Ed=Ed, nu=nu, wrinkling=True), ref.frames)
    A2 = np.array([[1.05, 0.02], [0.01, 1.03]])
    A = rotation([0.2, 1.0, 0.3], 0.6) @ np.array([[A2[0, 0], A2[0, 1], 0], [A2[1, 0], A2[1, 1], 0], [0, 0, 1]])
    x = X @ A.T
    resp = membrane_response(ref, mat, x)
    E = 0.5 * (A2.T @ A2 - np.eye(2))          # global-axis strain; all reference frames are in-plane
    C = Ed / (1 - nu**2) * np.array([[1, nu, 0], [nu, 1, 0], [0, 0, (1 - nu) / 2]])
    S = C @ np.array([E[0, 0], E[1, 1], 2 * E[0, 1]])
    S_tensor = np.array([[S[0], S[2]], [S[2], S[1]]])
    R = ref.frames[:, :2, :]                      # (m, 2 global, 2 local)
    S_global = np.einsum("mai,mij,mbj->mab", R, np.stack(
        [np.stack([resp.stress[:, 0], resp.stress[:, 2]], -1), np.stack([resp.stress[:, 2], resp.stress[:, 1]], -1)],
        -2), R)
    assert np.abs(S_global - S_tensor).max() < 1e-10 * np.abs(S).max()
    f = np.zeros((len(X), 3))
    np.add.at(f, tri, resp.forces)
    assert np.abs(f[inner]).max() < 1e-10 * np.abs(f).max()


@pytest.mark.parametrize("force", [5.0, 60.0, 150.0])
def test_uniaxial_strip_matches_st_venant_kirchhoff(force):
    """Uniaxial tension of a strip, St.Venant-Kirchhoff plane stress (analytic):
    S22 = 0 -> E22 = -nu E11, S11 = Ed E11, E11 = (l^2 - 1)/2, so the end force is
    P = b F11 S11 = b Ed l (l^2 - 1) / 2 and the width stretch l2 = sqrt(1 - nu (l^2 - 1))."""
    L, b, Ed, nu = 2.0, 0.5, 1e3, 0.3
    mesh = planform([[0, 0, 0], [L, 0, 0], [L, b, 0], [0, b, 0]], [8, 1], layout="structured")
    mesh = mesh.with_sets({"all": np.arange(mesh.n_nodes)})
    rs = [RestraintSpec(set="all", type="slide_plane", normal=(0, 0, 1)),       # in-plane problem
          RestraintSpec(set="leading_edge", type="slide_plane", normal=(1, 0, 0)),
          RestraintSpec(set="le_root", type="fixed"),
          # the far edge has two nodes: F/2 at each is the consistent load of a uniform traction
          RestraintSpec(set="trailing_edge", type="force", force=(force, 0, 0), name="pull")]
    model = build_model(mesh, Isotropic(Ed=Ed, nu=nu, wrinkling=False), rs,
                        solver=SolverSpec(tolerance=1e-12, max_iterations=60))
    res = solve_structure(model)
    assert res.converged, res.reason
    lam = brentq(lambda l: b * Ed * l * (l * l - 1) / 2 - force, 1.0, 3.0)
    x = res.positions
    lam_fe = (x[mesh.node_sets["trailing_edge"], 0].mean()) / L
    lam2_fe = (x[mesh.node_sets["tip"], 1] - x[mesh.node_sets["root"], 1]).mean() / b
    assert lam_fe == pytest.approx(lam, rel=1e-10)
    assert lam2_fe == pytest.approx(np.sqrt(1 - nu * (lam**2 - 1)), rel=1e-10)
    # the reaction of the sliding edge balances the pull
    assert res.reactions["leading_edge"][0] + res.reactions["le_root"][0] == pytest.approx(-force, rel=1e-9)


# ---------------------------------------------------------------- Newton

def clamped_square(n=8, pressure=0.1, **solver):
    mesh = planform(SQUARE, [n, n], layout="structured")
    mesh = mesh.with_sets({"rim": mesh.boundary_nodes})
    return build_model(mesh, Isotropic(Ed=1e3, nu=0.3), [RestraintSpec(set="rim", type="fixed")],
                       pressure=pressure, solver=SolverSpec(**solver))


def test_newton_converges_quadratically_near_the_solution():
    """Quadratic convergence (Newton-Kantorovich): r_{k+1} <= C r_k^2 with the exact tangent."""
    model = clamped_square(tolerance=1e-11, max_iterations=60)
    start = solve_structure(model)
    assert start.converged
    # restart close to the solution with plain Newton (no regularisation) to see the rate
    q0 = start.q * (1 + 0.05 * np.sin(np.arange(len(start.q))))
    res = newton(reduced_residual(model, model.pressure), q0, tol=1e-11, max_iter=20)
    assert res.converged, res.reason
    r = np.array(res.residual_history)
    useful = [(a, b) for a, b in zip(r[:-1], r[1:]) if 1e-9 < a < 1e-2]  # above the round-off floor
    assert len(useful) >= 2
    ratios = [np.log(b) / np.log(a) for a, b in useful]
    assert min(ratios) > 1.8, (r, ratios)
    assert max(b / a**2 for a, b in useful) < 10.0


def test_newton_reports_not_converged_with_a_reason():
    model = clamped_square(max_iterations=2)
    res = solve_structure(model)
    assert res.status == "not_converged" and not res.converged
    assert "not converged in 2 iterations" in res.reason
    assert res.iterations == 2


def test_reactions_balance_the_pressure_resultant():
    """Global equilibrium: the restraint forces on the membrane plus the pressure resultant
    (p times the current projected area vector) vanish."""
    model = clamped_square(n=6, pressure=0.1, tolerance=1e-11)
    res = solve_structure(model)
    x = res.positions
    tri = model.mesh.triangles
    area_vec = 0.5 * np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]]).sum(axis=0)
    total = res.reactions["rim"]
    np.testing.assert_allclose(total, -0.1 * area_vec, atol=1e-9 * 0.1)


# ---------------------------------------------------------------- Hencky's membrane

def hencky_coefficient(nu, terms=300):
    """Hencky (1915) series, as re-derived by Fichter (1997, NASA TP-3658): the Foppl
    membrane equations for a clamped circular membrane under uniform pressure reduce to
    g'' + 3 g'/rho = -1/g^2 with N_r = (Ed p^2 a^2 / 8)^(1/3) g(rho); g = sum c_k rho^(2k),
    (1 - nu) g(1) + g'(1) = 0 (no radial edge displacement), and
    w0 / a = (p a / Ed)^(1/3) * integral_0^1 rho / g drho."""
    def series(c0):
        c, h, s = np.zeros(terms + 1), np.zeros(terms + 1), np.zeros(terms + 1)
        c[0], h[0] = c0, 1 / c0
        s[0] = h[0] ** 2
        for k in range(terms):
            c[k + 1] = -s[k] / (4 * (k + 1) * (k + 2))
            h[k + 1] = -np.dot(h[: k + 1], c[k + 1:0:-1]) / c0    # h = 1/g
            s[k + 1] = np.dot(h[: k + 2], h[k + 1::-1])          # s = 1/g^2
        return c, h
    k = np.arange(terms + 1)
    c0 = brentq(lambda c0: (1 - nu) * series(c0)[0].sum() + (2 * k * series(c0)[0]).sum(), 0.5, 5.0)
    return float((series(c0)[1] / (2 * k + 2)).sum())


def hencky_by_shooting(nu):
    """Independent check of the series: integrate the same ODE from rho = 0 numerically."""
    def edge(c0):
        sol = solve_ivp(lambda r, y: [y[1], -1 / y[0] ** 2 - (3 * y[1] / r if r > 0 else 0), r / y[0]],
                        [1e-9, 1.0], [c0, -1e-9 / (4 * c0**2), 0.0], rtol=1e-12, atol=1e-14)
        return sol.y[:, -1]
    c0 = brentq(lambda c0: (1 - nu) * edge(c0)[0] + edge(c0)[1], 0.5, 5.0)
    return float(edge(c0)[2])


def disc(rings, a=1.0):
    """Structured polar triangulation of a disc: ring k has 6k nodes, 1 + 3 R (R + 1) nodes."""
    pts = [np.zeros((1, 2))]
    for k in range(1, rings + 1):
        th = 2 * np.pi * np.arange(6 * k) / (6 * k)
        pts.append(a * k / rings * np.c_[np.cos(th), np.sin(th)])
    pts = np.vstack(pts)
    tri = Delaunay(pts).simplices
    return validate(np.c_[pts, np.zeros(len(pts))], tri, {"rim": np.arange(len(pts) - 6 * rings, len(pts))})


def hencky_fe(rings, load=1e-4, nu=0.3, Ed=1e3, a=1.0):
    model = build_model(disc(rings, a), Isotropic(Ed=Ed, nu=nu), [RestraintSpec(set="rim", type="fixed")],
                        pressure=load * Ed / a, solver=SolverSpec(tolerance=1e-10, max_iterations=60))
    res = solve_structure(model)
    assert res.converged, res.reason
    return res.displacement[0, 2] / (a * load ** (1 / 3)), res


def test_hencky_series_coefficient():
    # the series and a numerical integration of the same ODE agree; 0.6534 for nu = 0.3
    assert hencky_coefficient(0.3) == pytest.approx(hencky_by_shooting(0.3), rel=1e-6)
    assert hencky_coefficient(0.3) == pytest.approx(0.6534, abs=1e-4)


def test_clamped_circular_membrane_matches_hencky_and_converges():
    """Clamped circular membrane, uniform pressure, started flat: centre deflection vs
    Hencky's solution (p a / Ed = 1e-4: strain ~1e-3, Green-Lagrange and follower-load
    effects measured at 2e-4 relative). Error must be < 1 % on the finest mesh and fall
    at an order ~2 in h (linear triangles; polygonal boundary error is also O(h^2))."""
    exact = hencky_coefficient(0.3)
    rings = np.array([4, 8, 16])
    errors = []
    for R in rings:
        w, res = hencky_fe(R)
        assert res.state.max() == 0  # Hencky's membrane is taut everywhere (N_theta = nu N_r at the rim)
        errors.append(abs(w / exact - 1))
    errors = np.array(errors)
    assert errors[-1] < 0.01
    order = np.polyfit(np.log(1.0 / rings), np.log(errors), 1)[0]
    assert 1.4 < order < 2.4, (errors, order)


# ---------------------------------------------------------------- wrinkling

def test_sheared_panel_wrinkles_along_the_tension_diagonal():
    """A wide panel in simple shear (bottom fixed, top moved by gamma H along x): tension
    field theory (Wagner 1929; Mansfield 1989; Roddeman et al. 1987) gives uniaxial tension
    along the major principal strain direction, at 45 deg + gamma/4 to the edges, of
    magnitude Ed e1 with e1 the major principal Green strain of the shear. The interior
    elements must be wrinkled with that stress and no element may carry compression."""
    W, H, gamma, Ed = 4.0, 1.0, 0.01, 1e3
    mesh = planform([[0, 0, 0], [W, 0, 0], [W, H, 0], [0, H, 0]], [32, 8], layout="structured")
    mesh = mesh.with_sets({"all": np.arange(mesh.n_nodes)})
    rs = [RestraintSpec(set="all", type="slide_plane", normal=(0, 0, 1)),
          RestraintSpec(set="root", type="fixed"),
          RestraintSpec(set="tip", type="displacement", displacement=(gamma * H, 0, 0))]
    model = build_model(mesh, Isotropic(Ed=Ed, nu=0.3), rs, solver=SolverSpec(tolerance=1e-10, max_iterations=100))
    res = solve_structure(model)
    assert res.converged, res.reason
    c = mesh.centroids
    interior = (np.abs(c[:, 0] - W / 2) < W / 4) & (np.abs(c[:, 1] - H / 2) < H / 4)
    assert np.all(res.state[interior] == WRINKLED)
    assert res.wrinkled_fraction > 0.5
    e11, e22, e12 = 0.0, 0.5 * gamma**2, 0.5 * gamma
    e1 = 0.5 * (e11 + e22) + np.hypot(0.5 * (e11 - e22), e12)
    angle = 0.5 * np.degrees(np.arctan2(2 * e12, e11 - e22))
    s1 = res.principal_stress[interior, 0]
    d = res.principal_direction[interior, 0]
    got = np.degrees(np.arctan2(d[:, 1], d[:, 0])) % 180
    print("wrinkle angle", angle, got.mean(), np.abs(got - angle).max(), "s1/Ed e1", (s1 / (Ed * e1)).min(),
          (s1 / (Ed * e1)).max(), "min s2/s1", res.principal_stress[:, 1].min() / res.principal_stress[:, 0].max())
    # finite panel (W = 4H, free ends): the centre field is uniform to ~1 deg / ~2 %
    assert abs(got.mean() - angle) < 0.2
    assert np.abs(got - angle).max() < 1.5
    assert np.allclose(s1, Ed * e1, rtol=0.03)
    # no compression beyond the documented residual stiffness: eps |C e*| with eps = 1e-4
    # (measured -1.9e-4 of the largest tension; |e2| exceeds e1 here, hence the bound 5 eps)
    assert res.principal_stress[:, 1].min() > -5e-4 * res.principal_stress[:, 0].max()


# ---------------------------------------------------------------- the paper's Fig. 3

def fig3_clew_force(n):
    """Triangular semispan wing of Jackson & Christie (1987) Fig. 1: leading edge AC fixed,
    clew B fixed, root chord AB a symmetry line; uniform pressure c_p = 1 (q = 1 Pa, c = 1 m),
    Ed = AE q c with AE = 1e3. Returns the x-component of the clew restraint force / (q c^2)."""
    mesh = planform([[0, 0, 0], [1, 0, 0], [1, 1, 0]], [n])
    rs = [RestraintSpec(set="leading_edge", type="fixed"),
          RestraintSpec(set="te_root", type="fixed", name="clew"),
          RestraintSpec(set="root", type="slide_plane", normal=(0, 1, 0), name="symmetry")]
    model = build_model(mesh, Isotropic(Ed=1e3, nu=0.3), rs, pressure=1.0,
                        solver=SolverSpec(tolerance=1e-10, max_iterations=100))
    res = solve_structure(model)
    assert res.converged, res.reason
    assert res.principal_stress[:, 1].min() > -5e-4 * res.principal_stress[:, 0].max()  # residual stiffness
    return res.reactions["clew"][0]


def test_fig3_clew_force_converges_with_element_size():
    """Paper: F_x(B) proportional to N^-1/2 = h/c (order 1 in h), seen over N = 16..49.
    Measured here over n = 4..32 (N = 16..1024): the clew is a point support of a tension
    field, whose displacement is singular there, and the observed order is ~0.45 in h
    (local orders 0.35, 0.45, 0.43 for n = 4-8-16-32; 0.42 from n = 32-64), i.e. N^-0.22 -
    not the paper's 1. Over the paper's own range (n = 4..7) a 1/n line fits within 1 %.
    We assert the measured order within [0.3, 0.6] and monotone convergence."""
    ns = np.array([4, 6, 8, 12, 16, 24, 32])
    F = np.array([fig3_clew_force(n) for n in ns])
    assert np.all(np.diff(F) < 0)
    # three-parameter fit F = F_inf + C h^p
    best = None
    for p in np.linspace(0.1, 2.0, 381):
        A = np.c_[np.ones(len(ns)), (1.0 / ns) ** p]
        coef, resid = np.linalg.lstsq(A, F, rcond=None)[:2]
        if best is None or resid[0] < best[0]:
            best = (resid[0], p, coef)
    _, p, (F_inf, C) = best
    assert 0.3 < p < 0.6, (F, p)
    # extrapolated clew force / (q c^2): a plausibility band, not a reference (the paper
    # gives no converged value); the outside checks here are the paper's own observation
    # (F linear in 1/n over n = 4..7) and the measured order
    assert 0.3 < F_inf < 0.6
    # the paper's range: F(n) nearly linear in 1/n for n = 4..7
    n4 = np.array([4, 5, 6, 7])
    F4 = np.array([fig3_clew_force(n) for n in n4])
    line = np.polyval(np.polyfit(1.0 / n4, F4, 1), 1.0 / n4)
    assert np.abs(line - F4).max() < 0.01 * F4.max()
