"""Check of the peer VLM wrappers (benchmarks/peers.py) and of our lattice against them.

As tests (needs the `bench` extra: aerosandbox, optvl; outside the default test path):

    python -m pytest benchmarks/test_peers_smoke.py

As a report with timings:   python benchmarks/test_peers_smoke.py [--no-timing]

1. Arrow wing (LE sweep 45 deg, taper 0, AR 4.5) at alpha = 2 and 4 deg with
   4x8 and 12x24 panels per half wing.  Lift slope and CDi/CL^2 are compared
   with the classical quadrilateral VLM values (Margason & Lamar): about
   0.0607 /deg and 0.071.
2. Timing at about 250 / 1000 / 2000 / 4000 unknowns.  Unknowns are counted
   as both peers solve them: 2 * n_chord * n_span, because both mirror the
   half wing into a full two-sided lattice.
"""

from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import peers  # noqa: E402

REF_SLOPE = 0.0607  # per degree (Margason & Lamar quadrilateral VLM)
REF_K = 0.071  # CDi / CL^2
TOL = 0.03  # "a few %": informational ok/OFF flag
HARD_TOL = 0.10  # beyond this the wrapper is considered broken (exit code 1)

PEERS = {"aerosandbox": peers.run_aerosandbox, "avl(optvl)": peers.run_avl}
MESHES = [(4, 8), (12, 24)]
# (n_chord, n_span per half) -> unknowns = 2 * n_chord * n_span
SCALING = [(5, 25), (10, 50), (10, 100), (10, 200)]


def flag(value, ref):
    err = value / ref - 1.0
    return f"{100 * err:+5.1f}% {'ok' if abs(err) <= TOL else 'OFF'}"


def accuracy():
    corners = peers.arrow_wing_corners(semispan=1.0, aspect_ratio=4.5)
    print(f"arrow wing corners: {corners}")
    print(f"reference: dCL/dalpha = {REF_SLOPE}/deg, CDi/CL^2 = {REF_K}  (tolerance {100 * TOL:.0f}%)\n")
    hdr = (
        f"{'peer':12s} {'mesh':>6s} {'N':>5s} {'CL(2)':>8s} {'CL(4)':>8s} {'slope/deg':>9s} {'vs ref':>10s}"
        f" {'CDi/CL2':>8s} {'vs ref':>10s} {'CDi_nf/CL2':>10s} {'CDi_tr/CL2':>10s} {'t_solve[s]':>10s}"
    )
    print(hdr)
    print("-" * len(hdr))
    rows = []
    for name, fn in PEERS.items():
        for nc, ns in MESHES:
            r2 = fn(corners, nc, ns, 2.0)
            r4 = fn(corners, nc, ns, 4.0)
            slope = (r4["CL"] - r2["CL"]) / 2.0
            k = r4["CDi"] / r4["CL"] ** 2
            k_nf = r4["CDi_nearfield"] / r4["CL"] ** 2
            k_tr = r4["CDi_trefftz"] / r4["CL"] ** 2
            print(
                f"{name:12s} {f'{nc}x{ns}':>6s} {r4['n_unknowns']:5d} {r2['CL']:8.5f} {r4['CL']:8.5f}"
                f" {slope:9.5f} {flag(slope, REF_SLOPE):>10s} {k:8.5f} {flag(k, REF_K):>10s}"
                f" {k_nf:10.5f} {k_tr:10.5f} {r4['time_s']:10.4f}"
            )
            rows.append((name, nc, ns, slope, k, r4))
    print(
        "\nCDi column = each peer's own induced drag: AeroSandbox near-field CD, AVL Trefftz CDff."
        "\nCDi_nf = near-field (Kutta-Joukowski); CDi_tr = Trefftz plane (for AeroSandbox it is"
        "\ncomputed by peers.py from AeroSandbox's vortex strengths)."
        "\nslope = (CL(4)-CL(2))/2; CDi/CL^2 at alpha = 4 deg."
        "\nNote: the Trefftz CDi/CL^2 of this lattice converges to ~0.0738 (e ~ 0.96) under"
        "\nrefinement (AVL 10x200: 0.07384), i.e. ~4% above the 0.071 reference; the lift slope"
        "\nconverges to ~0.0605/deg.\n"
    )
    # same lattice in both peers -> results must agree closely (wrapper consistency)
    by = {(r[1], r[2], r[0]): r[5] for r in rows}
    names = list(PEERS)
    for nc, ns in MESHES:
        a, v = by[(nc, ns, names[0])], by[(nc, ns, names[1])]
        dcl = abs(a["CL"] / v["CL"] - 1)
        dtr = abs(a["CDi_trefftz"] / v["CDi_trefftz"] - 1)
        dnf = abs(a["CDi_nearfield"] / v["CDi_nearfield"] - 1)
        print(f"peer agreement {nc}x{ns}: |dCL|/CL = {dcl:.1e}, |dCDi_tr| = {dtr:.1e}, |dCDi_nf| = {dnf:.1e} (relative)")
        if max(dcl, dtr, dnf) > 1e-5:
            print("   WARNING: peers disagree on the same lattice")
            rows.append(("agreement", nc, ns, float("nan"), float("nan"), None))
    print()
    return rows


def timing():
    corners = peers.arrow_wing_corners(semispan=1.0, aspect_ratio=4.5)
    print("Timing, arrow wing, alpha = 4 deg, uniform spacing; N = 2*n_chord*n_span (both halves solved)")
    hdr = (
        f"{'n_chord x n_span/half':>22s} {'N':>5s} | {'asb t[s]':>9s} {'asb mem[MB]':>11s} {'asb CL':>8s} |"
        f" {'avl t[s]':>9s} {'avl cached':>10s} {'avl mem[MB]':>11s} {'avl CL':>8s}"
    )
    print(hdr)
    print("-" * len(hdr))
    for nc, ns in SCALING:
        a = peers.run_aerosandbox(corners, nc, ns, 4.0)
        v = peers.run_avl(corners, nc, ns, 4.0)
        mem_v = "n/a" if v["peak_mem_mb"] is None else f"{v['peak_mem_mb']:.0f}"
        print(
            f"{f'{nc} x {ns}':>22s} {a['n_unknowns']:5d} | {a['time_s']:9.4f} {a['peak_mem_mb']:11.0f} {a['CL']:8.5f} |"
            f" {v['time_s']:9.4f} {v['time_s_cached']:10.4f} {mem_v:>11s} {v['CL']:8.5f}"
        )
        if a["n_unknowns"] != v["n_unknowns"]:
            print(f"   note: unknown counts differ (asb {a['n_unknowns']}, avl {v['n_unknowns']})")
    print(
        "\nt = best of 3 wall times of the solve step only (asb: VortexLatticeMethod.run();"
        "\navl: execute_run() with AIC/solution caches cleared).  avl cached = execute_run()"
        "\nreusing the factorised AIC.  asb mem = tracemalloc peak; avl mem = VmHWM growth"
        "\nduring the first solve (static Fortran arrays)."
    )


# ----------------------------------------------------------------------------- pytest

def _peer_slopes(nc, ns, semispan=2.25):
    corners = peers.arrow_wing_corners(semispan=semispan, aspect_ratio=4.5)
    out = {}
    for name, fn in PEERS.items():
        r2, r4 = fn(corners, nc, ns, 2.0), fn(corners, nc, ns, 4.0)
        out[name] = ((r4["CL"] - r2["CL"]) / 2.0, r4["CDi_trefftz"] / r4["CL"] ** 2, r4)
    return out


def test_peers_agree_on_the_same_lattice_and_match_the_classical_vlm():
    # AeroSandbox and AVL solve the same quadrilateral lattice: equal to 1e-6 (both codes
    # documented to agree to about 1e-7). The 4x8 arrow wing against Margason & Lamar's
    # quadrilateral-VLM values (0.0607 /deg, CDi/CL^2 0.071): within 1 % and 3 %.
    import pytest

    pytest.importorskip("aerosandbox")
    pytest.importorskip("optvl")
    got = _peer_slopes(4, 8)
    (_, _, ra), (sv, kv, rv) = got["aerosandbox"], got["avl(optvl)"]
    assert abs(ra["CL"] / rv["CL"] - 1) < 1e-6 and abs(ra["CDi_trefftz"] / rv["CDi_trefftz"] - 1) < 1e-6
    assert sv == pytest.approx(REF_SLOPE, rel=0.01)
    assert kv == pytest.approx(REF_K, rel=0.03)


def test_our_lattice_matches_avl_on_the_arrow_wing():
    # The project's quarter-chord triangular lattice (built-in case arrow-wing, 12x24) and
    # AVL's quadrilateral lattice (12x24 per half wing) tend to the same lifting-surface
    # limit; at this mesh our lift slope is 2.3 % below AVL's and rising with refinement
    # (0.0582, 0.0587, 0.0591 /deg at 4x8, 8x16, 12x24), the Trefftz CDi/CL^2 within 1 %.
    # Bands 3 % and 2 %: a 5 % error fails.
    import pytest

    pytest.importorskip("optvl")
    from membrane_core.analysis import solve_rigid
    from membrane_core.io.case import load_case

    corners = peers.arrow_wing_corners(semispan=2.25, aspect_ratio=4.5)
    r2, r4 = peers.run_avl(corners, 12, 24, 2.0), peers.run_avl(corners, 12, 24, 4.0)
    avl_slope, avl_k = (r4["CL"] - r2["CL"]) / 2.0, r4["CDi"] / r4["CL"] ** 2
    ours = {a: solve_rigid(load_case("arrow-wing", ["mesh.divisions=[12, 24]", f"flow.alpha_deg={a}"]))
            for a in (2.0, 4.0)}
    import numpy as np

    np.testing.assert_allclose(np.asarray(load_case("arrow-wing").mesh.corners, float), corners)  # same planform
    slope = (ours[4.0].CL - ours[2.0].CL) / 2.0
    assert slope == pytest.approx(avl_slope, rel=0.03)
    assert ours[4.0].CDi_trefftz / ours[4.0].CL ** 2 == pytest.approx(avl_k, rel=0.02)


def main(argv):
    print("versions:", peers.peer_versions(), "\n")
    rows = accuracy()
    def off(r, tol):
        # NaN rows (peer disagreement) compare False -> use "not <=" so they count as bad
        return not (abs(r[3] / REF_SLOPE - 1) <= tol and abs(r[4] / REF_K - 1) <= tol)

    soft = [r for r in rows if off(r, TOL)]
    hard = [r for r in rows if off(r, HARD_TOL)]
    if "--no-timing" not in argv:
        timing()
    if soft:
        print(f"\nnote: {len(soft)} case(s) outside {100 * TOL:.0f}% of the reference values (see table)")
    if hard:
        print(f"FAIL: {len(hard)} case(s) outside {100 * HARD_TOL:.0f}% or peers disagree")
        return 1
    print(f"OK: all cases within {100 * HARD_TOL:.0f}% of the references and peers agree")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
