"""The user-guide examples (docs/guide.md) run as a user runs them - a fresh Python
process per script - and their own checks pass (each exits non-zero on a failed check);
the plots they write are PNGs with content."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("matplotlib")

ROOT = Path(__file__).resolve().parents[1]
PNG = b"\x89PNG\r\n\x1a\n"


# The mainsail examples run here on its 100-element mesh (--divisions 10): their checks are
# about the workflow, not the mesh; at the default 1600 elements they take minutes.
@pytest.mark.parametrize("script, outputs, words, extra", [
    ("trim_study.py", ["trim_study.png", "trim_sail.png", "trim_study.csv"], "clew dz", ["--divisions", "10"]),
    ("vpp_polar.py", ["vpp_polar.png", "vpp_table.csv", "vpp_sweep.csv"], "AWS  AWA", ["--divisions", "10"]),
    ("hang_glider_ae.py", ["hang_glider_ae.png", "hang_glider_ae.csv", "hang_glider_rigid.csv"],
     "lift loss ratio per decade", []),
    ("sail_design.py", ["sail_sections.png", "sail_design.json"], "flying camber/draft", []),
])
def test_guide_example_runs_and_passes_its_checks(script, outputs, words, extra, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.run([sys.executable, str(ROOT / "examples" / script), "--out", str(tmp_path), *extra],
                       capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    assert words in p.stdout and "check failed" not in p.stdout + p.stderr
    for name in outputs:
        f = tmp_path / name
        assert f.is_file() and f.stat().st_size > 1000, name
        if name.endswith(".png"):
            assert f.read_bytes()[:8] == PNG


def test_vlm_convergence_example_passes_its_checks(tmp_path):
    out = tmp_path / "vc.png"
    p = subprocess.run([sys.executable, str(ROOT / "examples" / "vlm_convergence.py"), "--levels", "3",
                        "--out", str(out)], capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=300)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    assert "Richardson limit" in p.stdout and out.read_bytes()[:8] == PNG
