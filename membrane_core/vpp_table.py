"""The sail-force table for a VPP, from a finished boat-frame sweep CSV (docs/sweep.md)."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping, Sequence

from .io.case_schema import CaseError
from .io.case import CaseText, load_case
from .sweep_store import _cell, _format_rows, read_csv

VPP_COLUMNS = ("aws", "heel_deg", "awa_deg", "CL", "CD", "CD_viscous", "CD_total", "CX", "CX_total", "CY", "CH",
               "ce_height", "heel_arm", "reference_area", "dynamic_pressure", "separated", "status")


def check_vpp(case: str | CaseText, overrides: Sequence[str], grid: Mapping[str, Sequence]) -> None:
    c = load_case(case, list(overrides))
    if c.frame != "boat":
        raise CaseError(f"--vpp needs a boat-frame case; {c.source} has frame = {c.frame!r}")
    if c.flow.tws is not None:
        raise CaseError("--vpp tabulates apparent wind: the case must give flow.aws/awa_deg, not tws/twa_deg")
    if "flow.awa_deg" not in grid:
        raise CaseError("--vpp needs a sweep of the apparent wind angle: --set flow.awa_deg=START:STOP:STEP")


def write_vpp_table(csv_path, vpp_path, case: str | CaseText, overrides: Sequence[str] = (),
                    keys: Sequence[str] = ()) -> Path:
    """Write the sail-force table (docs/sweep.md) from a finished boat-frame sweep CSV."""
    import numpy as np

    from .aero.flow import heel_rotation

    _, rows = read_csv(csv_path)
    base = load_case(case, list(overrides))
    out = []
    for row in rows:
        items = list(overrides) + [f"{k}={row[k]}" for k in keys if k in row]
        try:
            flow = load_case(case, items).flow
        except CaseError:
            flow = base.flow
        num = {}
        for k in ("CL", "CDi", "CD_viscous", "CD_total", "drive_total", "drive", "side", "heel_moment", "ce_height", "reference_area", "dynamic_pressure",
                  "force.y", "force.z"):
            v = row.get(k, "")
            num[k] = float(v) if v not in ("", None) else float("nan")
        qa = num["dynamic_pressure"] * num["reference_area"]
        h = float(flow.heel_deg or 0.0)
        n = heel_rotation(h) @ np.array([0.0, 1.0, 0.0])
        f_heel = num["force.y"] * n[1] + num["force.z"] * n[2]
        ok = math.isfinite(f_heel) and abs(f_heel) > 1e-12
        out.append({
            "aws": _cell(float(flow.aws)), "heel_deg": _cell(h), "awa_deg": _cell(float(flow.awa_deg or 0.0)),
            "CL": _cell(num["CL"]), "CD": _cell(num["CDi"]),
            "CD_viscous": _cell(num["CD_viscous"]), "CD_total": _cell(num["CD_total"]),
            "CX": _cell(num["drive"] / qa), "CX_total": _cell(num["drive_total"] / qa), "CY": _cell(num["side"] / qa), "CH": _cell(f_heel / qa),
            "ce_height": _cell(num["ce_height"]),
            "heel_arm": _cell(num["heel_moment"] / f_heel if ok else float("nan")),
            "reference_area": _cell(num["reference_area"]), "dynamic_pressure": _cell(num["dynamic_pressure"]),
            "separated": row.get("separated", ""),
            "status": row.get("status", ""),
            "_sort": (float(flow.aws), h, float(flow.awa_deg or 0.0)),
        })
    out.sort(key=lambda r: r["_sort"])
    path = Path(vpp_path)
    try:
        path.write_text(_format_rows(VPP_COLUMNS, out, header=True))
    except OSError as exc:
        raise CaseError(f"--vpp {path}: cannot write it ({exc.strerror or exc})") from None
    return path
