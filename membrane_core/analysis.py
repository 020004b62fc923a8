"""Solve a case: the single entry point behind the CLI, the Python API and the FMU."""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import replace

import numpy as np

from .aero import lattice as lattice_mod
from .aero import vlm
from .aero.kernels import one_blas_thread
from .io.case_schema import SEQUENCING, Case, CaseError, FlowSpec
from .io.case_mesh import build_mesh, reference_values
from .solve.aeroelastic import AeroelasticModel
from .solve import reduction
from .solve.coupled import CoupledResult, forget_verdicts, solve_coupled
from .aero.flow import BoatOnset, apparent_onset, boat_axes, heel_rotation, wing_axes, wing_onset
from .io.mesh import MeshError, element_areas
from .io.transfer import interpolate
from .io.results import Result
from .aero.validity import flow_warnings
from .sail_results import sail_results
from .aero import viscous
from .io.sections import sections
from .structure.from_case import build_structure
from .structure.equilibrium import StructureResult
from .structure.model import StructureError
from .solve.structural import solve_structure
from .solve.wake_relax import relax_coupled, relax_rigid


def onset_for(case: Case):
    """Onset flow of a case. Wing frame: speed, alpha, beta. Boat frame: the apparent wind
    (aws, awa_deg) at the reference height, or the true wind (tws, twa_deg, boat_speed,
    gradient_exponent) giving a twisted apparent wind over the sail's height."""
    f = case.flow
    if case.frame == "wing":
        if f.speed <= 0:
            raise CaseError(f"{case.source}: [flow] speed = {f.speed} must be positive for an aerodynamic solve")
        return wing_onset(f.speed, f.alpha_deg, f.beta_deg)
    if f.tws is not None:
        if f.aws is not None:
            raise CaseError(f"{case.source}: [flow] give either aws/awa_deg (apparent) or tws/twa_deg (true wind)")
        onset = BoatOnset(f.tws, f.twa_deg or 0.0, f.boat_speed or 0.0, f.reference_height, f.gradient_exponent)
    else:
        onset = apparent_onset(f.aws, f.awa_deg or 0.0, f.reference_height)
    if np.linalg.norm(onset.reference_velocity[:2]) <= 0:
        raise CaseError(f"{case.source}: [flow] the apparent wind at the reference height is zero")
    return onset


def axes_for(case: Case, onset) -> tuple[np.ndarray, np.ndarray]:
    return (boat_axes if case.frame == "boat" else wing_axes)(onset.reference_velocity)


def rig_for(case: Case, mesh):
    """Apply heel (boat frame): rotate the mesh and every restraint vector about the x
    axis through the origin. Sets were selected on the upright rig."""
    heel = case.flow.heel_deg if case.frame == "boat" else 0.0
    if not heel:
        return case, mesh
    R = heel_rotation(heel)
    turn = (lambda v: None if v is None else tuple(R @ np.asarray(v)))
    restraints = tuple(replace(r, direction=turn(r.direction), normal=turn(r.normal), bend=turn(r.bend),
                               displacement=turn(r.displacement), force=turn(r.force)) for r in case.restraints)
    battens = tuple(replace(b, start=turn(b.start), end=turn(b.end)) for b in case.battens)
    return replace(case, restraints=restraints, battens=battens), replace(mesh, nodes=mesh.nodes @ R.T)


def boat_outputs(force, moment) -> dict[str, float]:
    """Drive (+ forward), side force (+ to port), heeling moment about the x axis at the
    waterline (+ heeling to port) and centre-of-effort height = heel_moment / side."""
    fx, fy = float(force[0]), float(force[1])
    heel_moment = -float(moment[0])
    return {"drive": fx, "side": fy, "heel_moment": heel_moment,
            "ce_height": heel_moment / fy if abs(fy) > 1e-12 * (abs(fx) + 1.0) else float("nan")}


def lattice_for(case: Case, mesh, onset=None) -> vlm.Lattice:
    """The case's lattice on `mesh` (the rig as it stands, heel applied)."""
    onset = onset if onset is not None else onset_for(case)
    check_images(case, onset)
    try:
        return lattice_mod.build_lattice(mesh, case.aero.trailing_edge, case.aero.symmetry, case.aero.water_plane_z,
                                         kind=case.aero.lattice, flow=onset.velocity(mesh.nodes))
    except MeshError as exc:
        raise CaseError(f"{case.source}: [aero] {exc}") from None


def check_images(case: Case, onset) -> None:
    """A mirror image is only the right model when the onset flow is itself symmetric
    about the plane: no sideslip with a y=0 symmetry plane, no flow through the water."""
    v = onset.reference_velocity
    speed = float(np.linalg.norm(v))
    sym = (case.aero.symmetry or "").replace(" ", "")
    if sym:
        axis = "xyz".index(sym[0])
        if abs(v[axis]) > 1e-9 * speed:
            what = ("[flow] beta_deg = %g" % case.flow.beta_deg if case.frame == "wing" and axis == 1
                    else "the onset flow")
            raise CaseError(f"{case.source}: [aero] symmetry = {case.aero.symmetry!r} with {what}: the flow "
                            f"crosses the mirror plane, so the image is not a symmetric half; mesh the whole "
                            f"wing and remove symmetry, or set the sideslip to 0")
    if case.aero.water_plane_z is not None and abs(v[2]) > 1e-9 * speed:
        what = "[flow] alpha_deg = %g" % case.flow.alpha_deg if case.frame == "wing" else "the onset flow"
        raise CaseError(f"{case.source}: [aero] water_plane_z with {what}: the onset flow crosses the water "
                        f"plane; give the incidence by rotating the wing (corners or twist) with alpha_deg = 0, "
                        f"or remove water_plane_z")


def solve_rigid(case: Case, mesh=None) -> Result:
    """Pure aerodynamics on the unloaded shape (the --rigid solve)."""
    mesh = mesh if mesh is not None else build_mesh(case)
    if not case.aero.enabled:
        raise CaseError(f"{case.source}: --rigid needs aerodynamics; [aero] enabled is false")
    case, mesh = rig_for(case, mesh)
    onset = onset_for(case)
    lattice = lattice_for(case, mesh, onset)
    if case.aero.wake == "relaxed":
        chord = reference_values(case, mesh)[1]
        sol, lattice, relax = relax_rigid(lattice, mesh.nodes, onset, case.flow.rho, chord)
        return with_wake(aero_result(case, mesh, mesh.nodes, onset, sol, status="converged", iterations=0,
                                     residual=0.0, lattice=lattice), relax, chord, lattice)
    sol = vlm.solve(lattice, mesh.nodes, onset, case.flow.rho)
    return aero_result(case, mesh, mesh.nodes, onset, sol, status="converged", iterations=0, residual=0.0,
                       lattice=lattice)


def with_wake(result: Result, relax, chord: float, lattice: vlm.Lattice) -> Result:
    """The result with the relaxed wake's pass count and last move (m), a warning when it
    did not settle (solve/wake_relax.py), and the wake's chain offsets (t, K+1, 3) m in
    fields["wake"] (a warm start for the next solve)."""
    extra = {**result.extra, "wake_passes": relax.passes, "wake_change": relax.change,
             "wake_force_change": relax.force_change}
    return replace(result, extra=extra, warnings=tuple(result.warnings) + relax.warnings(chord),
                   fields={**result.fields, "wake": lattice.wake.offsets})


def aero_result(case: Case, mesh, nodes, onset, sol: vlm.VLMSolution, structure: StructureResult | None = None,
                aeroelastic_number: float | None = None, lattice: vlm.Lattice | None = None, **status) -> Result:
    area, chord = reference_values(case, mesh)
    vref = onset.reference_velocity
    q = 0.5 * case.flow.rho * float(vref @ vref)
    drag_dir, lift_dir = axes_for(case, onset)
    lift, drag = float(sol.force @ lift_dir), float(sol.force @ drag_dir)
    fields = {"pressure_jump": sol.pressure_jump, "gamma": sol.gamma, "normals": sol.normals}
    extra = structure_fields(structure) if structure is not None else {}
    if case.frame == "boat":
        extra["extra"] = boat_outputs(sol.force, sol.moment)
    fields.update(extra.pop("fields", {}))
    if case.sails and lattice is not None:     # a rig: per-sail slices of the solution (sail_results.py)
        extra["sails"] = sail_results(case, mesh, lattice, onset, sol, q=q, drag_dir=drag_dir, lift_dir=lift_dir,
                                      structure=structure)
    result = Result(case=case.name, CL=lift / (q * area), CDi=drag / (q * area),
                    CDi_trefftz=sol.trefftz_drag / (q * area), lift=lift, drag=drag,
                    force=tuple(sol.force), moment=tuple(sol.moment), reference_area=area,
                    reference_chord=chord, dynamic_pressure=q, aeroelastic_number=aeroelastic_number, mesh=mesh,
                    nodes=np.asarray(nodes), fields=fields, **extra, **status)
    more, separation = viscous_fields(case, onset, sol, q * area, np.asarray(nodes), mesh.triangles)
    if "extra" in more:
        more["extra"] = {**result.extra, **more["extra"]}
    result = replace(result, **more, sections=sections(mesh, np.asarray(nodes), frame=case.frame))
    if result.status == "converged":      # the validity range travels with every result (API, CLI, FMU)
        result = replace(result, warnings=tuple(flow_warnings(case, result, onset)) + separation)
    return result


def viscous_fields(case: Case, onset, sol: vlm.VLMSolution, qS: float, nodes: np.ndarray,
                   mesh_triangles: np.ndarray) -> tuple[dict, tuple[str, ...]]:
    """Result keyword arguments of the viscous forces (aero/viscous.py) on the solved
    lattice: profile drag, windage, their sum and drag_total, the strips, `separated`;
    in the boat frame drive_total (drive with the viscous force's x part). Empty when
    [viscous] enabled = false. Also the separation warning (empty or one line)."""
    model = viscous.model_from_spec(case.viscous)
    if model is None or not np.isfinite(sol.pressure_jump).all():
        return {}, ()
    axes = boat_axes if case.frame == "boat" else wing_axes
    f = (sol.pressure_jump * sol.areas)[:, None] * sol.normals        # the lattice's normal force per element
    # strips measure the surface itself (the lattice's loops sit a quarter panel downstream)
    tri = mesh_triangles
    area = element_areas(nodes, tri)
    vf = viscous.viscous_forces(model, f, area, nodes[tri].mean(axis=1), sol.normals, onset, case.flow.rho, axes,
                                nodes)
    d_ref, _ = axes(onset.reference_velocity)
    induced = float(sol.force @ d_ref)
    st = vf.strips
    out = {"drag_profile": vf.drag_profile, "drag_windage": vf.drag_windage, "drag_viscous": vf.drag,
           "drag_total": induced + vf.drag, "CD_viscous": vf.drag / qS, "CD_total": (induced + vf.drag) / qS,
           "separated": bool(st.separated.any()),
           "strips": tuple({"span_position": float(p), "cl": float(c), "cd": float(d), "drag": float(D),
                            "separated": bool(x)}
                           for p, c, d, D, x in zip(st.span_position, st.cl, st.cd, st.drag, st.separated))}
    if case.frame == "boat":
        out["extra"] = {"drive_total": float(sol.force[0] + vf.force[0])}
    warning = viscous.separation_warning(vf, model.polar)
    return out, ((warning,) if warning else ())


def structure_fields(sr: StructureResult) -> dict:
    """Result keyword arguments for the structural part of a solve."""
    sig = sr.principal_stress
    return {
        "reactions": {k: tuple(float(t) for t in v) for k, v in sr.reactions.items()},
        "cable_tension": dict(sr.cable_tension),
        "stress": dict(sr.stress_summary),
        "wrinkled_fraction": sr.wrinkled_fraction, "slack_fraction": sr.slack_fraction,
        "stable": sr.stable, "smallest_eigenvalue": sr.smallest_eigenvalue, "batten_moment": sr.batten_moment,
        "fields": {"principal_stress": sig, "principal_direction": sr.principal_direction, "state": sr.state,
                   "principal_strain": sr.principal_strain, "displacement": sr.displacement},
    }


def material_for(case: Case, mesh):
    """The case's material, with an aeroelastic number turned into Ed = AE q c."""
    mat = case.material
    if mat.aeroelastic_number is None or mat.Ed is not None or mat.E is not None:
        return case
    if not case.aero.enabled:
        return case  # build_structure explains that AE needs a flow
    onset = onset_for(case)
    _, chord = reference_values(case, mesh)
    v = onset.reference_velocity
    q = 0.5 * case.flow.rho * float(v @ v)
    return replace(case, material=replace(mat, Ed=mat.aeroelastic_number * q * chord))


# Models built for recent cases, by the case with its flow removed (heel kept): the mesh,
# the structural model and the lattice topology do not change with the wind, so a
# sequence of solves of one case (FMU steps, a sweep's chain) builds them once. The
# quarter-chord map follows the flow direction and is rebuilt for every solve.
_MODELS: OrderedDict[str, tuple] = OrderedDict()
_MODELS_KEPT = 4


def _without_flow(case: Case) -> str:
    """A key for everything of a case except its onset (the heel rotates the rig: kept)."""
    key = repr(replace(case, flow=FlowSpec(heel_deg=case.flow.heel_deg),
                       sails=tuple(replace(s, flow=FlowSpec()) for s in case.sails)))
    ms = case.mesh
    if ms.file is not None:     # a mesh file edited between two solves is read again
        path = ms.file if ms.file.is_absolute() else case.base_dir / ms.file
        try:
            key += repr(path.stat().st_mtime_ns)
        except OSError:
            pass
    return key


def clear_model_cache() -> None:
    """Forget the cached models (the next build starts from the case), the stability
    verdicts kept with them (coupled.known_verdict) and their reduced tangents' patterns
    (reduction.reduced_tangents)."""
    _MODELS.clear()
    forget_verdicts()
    reduction.forget()


def _cached(key: str, build):
    if key in _MODELS:
        _MODELS.move_to_end(key)
        return _MODELS[key]
    value = build()
    _MODELS[key] = value
    while len(_MODELS) > _MODELS_KEPT:
        _MODELS.popitem(last=False)
    return value


def build_aeroelastic(case: Case, mesh=None, *, cache: bool = True) -> tuple[AeroelasticModel, object]:
    """The coupled model of a case and its mesh. With cache (and no mesh given) the mesh,
    structural model and lattice topology of an earlier case that differs only in its
    flow are reused; the result is the same as a fresh build."""
    cache = cache and mesh is None
    if cache:
        mesh = _cached("mesh " + _without_flow(case), lambda: build_mesh(case))
    mesh = mesh if mesh is not None else build_mesh(case)
    case = material_for(case, mesh)
    case, mesh = rig_for(case, mesh)

    def build():
        try:
            structure = build_structure(case, mesh)
        except StructureError as exc:
            raise CaseError(f"{case.source}: {exc}") from None
        return mesh, structure, lattice_for(case, mesh, onset_for(case))

    if cache:
        mesh, structure, lattice = _cached("model " + _without_flow(case), build)
        onset = onset_for(case)
        check_images(case, onset)
        lattice = lattice_mod.with_flow(lattice, mesh, onset.velocity(mesh.nodes))
    else:
        mesh, structure, lattice = build()
        onset = onset_for(case)
    _, chord = reference_values(case, mesh)
    model = AeroelasticModel(structure=structure, lattice=lattice, onset=onset, rho=case.flow.rho,
                             aero_stiffness=case.solver.aero_stiffness,
                             geometry_tolerance=1e-3 * case.solver.tolerance * chord,
                             assess_stability=case.solver.stability)
    return model, mesh


def solve(case: Case, *, rigid: bool = False, x0: np.ndarray | None = None,
          warm_iterations: int | None = None, wake0: np.ndarray | None = None,
          predicted: np.ndarray | None = None) -> Result:
    """Solve a case: rigid=True freezes the shape (pure aerodynamics); a case with
    [aero] enabled = false is a structure-only solve under [load] pressure; otherwise the
    coupled aeroelastic solve (warm-started from node positions x0 when given, with at
    most `warm_iterations` Newton iterations before a fresh start; default: the case's
    max_iterations). With [aero] wake = "relaxed", wake0 is a neighbouring solve's wake
    (its fields["wake"]) to start the relaxation from, with x0. predicted: a start
    extrapolated along the inputs' path, tried before x0 (cosim.secant_start; not used with
    a relaxed wake)."""
    if rigid:
        return solve_rigid(case)
    if not case.aero.enabled:
        return solve_structure_case(case, x0)
    relax = None
    if case.aero.wake == "relaxed":
        model, mesh = build_aeroelastic(case)
        with one_blas_thread():
            out, model, relax, total = relax_coupled(model, reference_values(case, mesh)[1], x0, warm_iterations,
                                                     wake0)
        out = replace(out, iterations=total)
    else:
        out, model, mesh = solve_coupled_case(case, x0, warm_iterations=warm_iterations, predicted=predicted)
    sr = out.structure
    ed = float(np.mean(model.structure.material.Ed)) if hasattr(model.structure.material, "Ed") else None
    area, chord = reference_values(case, mesh)
    v = model.onset.reference_velocity
    q = 0.5 * case.flow.rho * float(v @ v)
    result = aero_result(case, mesh, sr.positions, model.onset, out.aero, structure=sr,
                         aeroelastic_number=None if ed is None else ed / (q * chord), status=out.status,
                         iterations=out.iterations, residual=sr.residual, reason=out.reason, lattice=model.lattice)
    return result if relax is None else with_wake(result, relax, chord, model.lattice)


#: a mesh with more elements than this can be started from the solution on a coarser mesh
SEQUENCE_MIN_ELEMENTS = 150
# Newton iterations on the interpolated coarse solution before the ramp. Measured with 60:
# the built-in mainsail's frozen-lattice start is no longer cut off at 784-2500 elements,
# but at 1600 elements the cold solve then lands on a second stable equilibrium, 0.13-0.23 %
# from the one the FMU's path reaches (docs/convergence.md); kept at 30.
SEQUENCE_BUDGET = 30
SEQUENCE_TOLERANCE = 1e-4  # a coarse level need only be closer than its discretisation error


def coarse_case(case: Case) -> Case | None:
    """The case on a generated mesh of half the divisions (rounded up), or None when the
    mesh comes from a file."""
    spec = case.mesh
    if spec.generator is None:
        return None
    return replace(case, mesh=replace(spec, divisions=tuple(max(1, -(-int(d) // 2)) for d in spec.divisions)))


def coarse_guess(case: Case, model: AeroelasticModel, sequencing: str, options: dict):
    """Positions (n, 3) m on this case's mesh from its solution on the mesh of half the
    divisions (solved to SEQUENCE_TOLERANCE without its stability test, the same way
    recursively), interpolated linearly; (None, 0) when there is no coarser generated mesh
    or its solve fails. Returns (positions, the coarse levels' iterations)."""
    small = coarse_case(case)
    if small is None:
        return None, 0
    loose = replace(small, solver=replace(small.solver, tolerance=max(small.solver.tolerance, SEQUENCE_TOLERANCE)))
    options = {k: v for k, v in options.items() if k != "predicted"}     # this mesh's, not the coarse one's
    c_out, c_model, _ = solve_coupled_case(loose, sequencing=sequencing, **{**options, "assess_stability": False})
    if not c_out.converged or c_model.structure.mesh.n_elements >= model.structure.mesh.n_elements:
        return None, 0
    ref_c, ref_f = c_model.structure.mesh.nodes, model.structure.mesh.nodes
    return ref_f + interpolate(ref_c, c_model.structure.mesh.triangles, c_out.structure.positions - ref_c,
                               ref_f), c_out.iterations


def solve_coupled_case(case: Case, x0: np.ndarray | None = None, *, warm_iterations: int | None = None,
                       sequencing: str | None = None, **options) -> tuple[CoupledResult, AeroelasticModel, object]:
    """The coupled solve of a case on one BLAS thread -> (result, model, mesh).

    Without a start x0 and on a generated mesh of more than SEQUENCE_MIN_ELEMENTS
    elements, mesh sequencing: the solution on the mesh of half the divisions (coarse_guess),
    interpolated onto this mesh, is a first guess (SEQUENCE_BUDGET iterations). sequencing
    (default: the case's `[solver] sequencing`) "fallback" tries it only when the
    frozen-lattice solve from the tensioned-membrane guess stalls, and computes it only
    then; "first" tries it before the tensioned guess; "off" never. Measured on the built-in cases (docs/coupled.md):
    the mainsail's coarse guess (its corner rings held by fewer nodes on the coarser mesh)
    is a poorer start than the tensioned guess at 1024-2500 elements and was spent in
    vain; the triangular sail's is the better one at 2601 elements (3.7 against 6.1 s).
    The coarse levels' iterations are counted in the result's `iterations`; the converged
    answer is this mesh's, the start only changes the path.
    options: passed to solve_coupled on every level (frozen_lattice, merit)."""
    sequencing = case.solver.sequencing if sequencing is None else sequencing
    if sequencing not in SEQUENCING:
        raise ValueError(f"sequencing must be one of {SEQUENCING}, not {sequencing!r}")
    model, mesh = build_aeroelastic(case)
    coarse_iterations = [0]
    fallback = None
    if x0 is None and sequencing != "off" and mesh.n_elements > SEQUENCE_MIN_ELEMENTS and \
            case.mesh.generator is not None:
        def guess():
            x, coarse_iterations[0] = coarse_guess(case, model, sequencing, options)
            return x
        if sequencing == "first":
            x0 = guess()
            if x0 is not None:
                warm_iterations = SEQUENCE_BUDGET
                options = {**options, "start_label": "coarse-mesh guess", "x0_is_guess": True}
        else:
            fallback = ("coarse-mesh guess", guess, SEQUENCE_BUDGET)
    with one_blas_thread():
        out = solve_coupled(model, x0, warm_iterations=warm_iterations, fallback_guess=fallback, **options)
    if coarse_iterations[0]:
        out = replace(out, iterations=out.iterations + coarse_iterations[0],
                      log=(f"coarse meshes: {coarse_iterations[0]} iterations",) + out.log)
    return out, model, mesh


def solve_structure_case(case: Case, x0: np.ndarray | None = None) -> Result:
    mesh = build_mesh(case)
    try:
        model = build_structure(case, mesh)
    except StructureError as exc:
        raise CaseError(f"{case.source}: {exc}") from None
    sr = solve_structure(model, x0=x0)
    extra = structure_fields(sr)
    fields = extra.pop("fields")
    return Result(case=case.name, status=sr.status, iterations=sr.iterations, residual=sr.residual, CL=None,
                  CDi=None, CDi_trefftz=None, lift=None, drag=None, force=None, moment=None, reference_area=None,
                  reference_chord=None, dynamic_pressure=None, aeroelastic_number=None, mesh=mesh,
                  nodes=sr.positions, fields=fields, reason=sr.reason, **extra)
