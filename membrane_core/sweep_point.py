"""One point of a sweep (sweep.py): its solve from the chain's predicted start, its CSV
row and VTU file, and the ParaView collection of a sweep's VTU files."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

from .io.case import CaseText, load_case
from .io.case_mesh import build_mesh
from .io.case_schema import CaseError
from .io.mesh import MeshError
from .io.outputs import one_line
from .structure.model import StructureError
from .sweep_grid import Point
from .sweep_store import _cell, flatten_result

USER_ERRORS = (CaseError, MeshError, StructureError)
#: Newton iterations a point's predicted start gets before its solve starts afresh
WARM_START_ITERATIONS = 20


def override_item(key: str, value: Any) -> str:
    """The --set item KEY=VALUE for a grid value (TOML syntax)."""
    if isinstance(value, bool):
        return f"{key}={'true' if value else 'false'}"
    if isinstance(value, (int, float)):
        return f"{key}={value!r}"
    return f"{key}={_toml_string(str(value))}"


def _toml_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def solve_point(case: str | CaseText, overrides: Sequence[str], keys: Sequence[str], point: Point, prev=None,
                vtu: bool = False, rigid: bool = False):
    """Solve one grid point. ``prev`` is the return value of the previous point of the
    same chain (None at the start of a chain). Returns ``(index, row, warm, vtu_bytes)``
    where row is the CSV cells of the point, warm the chain's last (up to) two converged
    shapes as ((last-axis value, node positions), ...) to start the next point from, and
    vtu_bytes the point's VTU file when ``vtu`` is set and the solve produced a shape (else
    None; the bytes travel back to the client, so a remote worker needs no shared folder).
    ``rigid`` freezes the shape (as `solve --rigid`; no warm start is needed). Never raises
    for a failing point."""
    from threadpoolctl import threadpool_limits

    from .aero.kernels import serial_dense
    from .analysis import solve

    warm = () if point.start or prev is None else tuple(prev[2] or ())
    vtu_bytes = None
    row = {k: _cell(v) for k, v in zip(keys, point.values)}
    items = list(overrides) + [override_item(k, v) for k, v in zip(keys, point.values)]
    try:
        c = load_case(case, items)
        if warm and any(x.shape != (build_mesh(c).n_nodes, 3) for _, x in warm):
            warm = ()       # a swept mesh key: the neighbours' shapes do not fit
        # one BLAS thread per solve wherever it runs, the largest dense operations included
        # (kernels.serial_dense: the workers run side by side): dask workers start with one,
        # and the same thread count gives the same rounding, so every backend writes the same bytes
        with threadpool_limits(limits=1, user_api="blas"), serial_dense():
            result = solve(c, rigid=True) if rigid else \
                solve(c, x0=predict(warm, point.values[-1]), warm_iterations=WARM_START_ITERATIONS)
        data = result.to_json()
        row.update(flatten_result(data))
        row["status"] = data.get("status") or ""
        row["reason"] = _cell(data.get("reason") or "")
        if result.status == "converged":
            row["warnings"] = _cell("; ".join(result.warnings))
            warm = (warm + ((point.values[-1], result.nodes),))[-2:]
        if vtu:
            vtu_bytes = _vtu_bytes(result)
    except USER_ERRORS as exc:
        row["status"], row["reason"] = "invalid", one_line(exc)
    except Exception as exc:  # noqa: BLE001 - a failing point is recorded, the sweep goes on
        row["status"], row["reason"] = "error", f"{type(exc).__name__}: {one_line(exc)}"
    return point.index, row, warm, vtu_bytes


def predict(warm: Sequence[tuple[Any, Any]], value: Any):
    """The starting shape for the point at last-axis ``value`` from the chain's last two
    converged points ((v0, x0), (v1, x1)): the secant (linear) extrapolation
    x1 + (x1 - x0)(v - v1)/(v1 - v0) along the sweep; the last shape alone when there is
    one, or the values are not numbers; None (a fresh start) when there is none. On the
    mainsail's AWA sweeps the secant start needs 5-13 Newton iterations where the
    neighbour's shape needs 12-52 (docs/benchmarks.md)."""
    if not warm:
        return None
    v1, x1 = warm[-1]
    if len(warm) < 2:
        return x1
    v0, x0 = warm[-2]
    nums = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (v0, v1, value))
    if not nums or v1 == v0:
        return x1
    return x1 + (x1 - x0) * ((float(value) - float(v1)) / (float(v1) - float(v0)))


def _vtu_bytes(result) -> bytes:
    import tempfile

    from .io.export import write_result_vtu

    with tempfile.TemporaryDirectory(prefix="membrane-sweep-") as tmp:
        f = Path(tmp) / "point.vtu"
        write_result_vtu(f, result)
        return f.read_bytes()


def vtu_name(index: int) -> str:
    """File name of grid point ``index`` (0-based, the CSV's data-row order) in --vtu-dir."""
    return f"point_{index:05d}.vtu"


def write_pvd(vtu_dir: Path, points: Sequence[Point], keys: Sequence[str]) -> Path | None:
    """A ParaView collection (sweep.pvd) of the points' VTU files present in ``vtu_dir``,
    one "timestep" per grid point (its index), so ParaView's time slider steps through the
    sweep. Returns its path, or None when there is no file."""
    lines = []
    for p in points:
        if (vtu_dir / vtu_name(p.index)).is_file():
            what = ", ".join(f"{k}={_cell(v)}" for k, v in zip(keys, p.values))
            lines.append(f'    <DataSet timestep="{p.index}" part="0" file="{vtu_name(p.index)}"/>'
                         f'  <!-- {what.replace("--", "- -")} -->')
    if not lines:
        return None
    path = vtu_dir / "sweep.pvd"
    path.write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
                    + "\n".join(lines) + "\n  </Collection>\n</VTKFile>\n")
    return path
