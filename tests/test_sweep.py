"""membrane-wing sweep: grid parsing, CSV rows, backends (in-process, LocalCluster, external
scheduler) byte-identical, interrupt + --resume, failing points, VPP table, bad input."""
from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from membrane_core.io.case_schema import CaseError
from membrane_core.sweep import grid_points, main, parse_grid, run_sweep, write_vpp_table

CASE = "triangular-sail"
FAST = ["mesh.divisions=[4]"]
ALPHA = {"flow.alpha_deg": [4.0, 6.0, 8.0, 10.0, 12.0, 14.0]}
ENV = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}


def rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


# ----------------------------------------------------------------------------- grid
def test_parse_grid_ranges_and_lists():
    g = parse_grid(["flow.alpha_deg=0:1:0.1", "solver.max_iterations=10:30:10", "flow.speed=8,10.5,12",
                    "flow.beta_deg=5:-5:-5", "flow.rho=1.2:1.2:0.1", "solver.aero_stiffness=none,follower"])
    assert list(g) == ["flow.alpha_deg", "solver.max_iterations", "flow.speed", "flow.beta_deg", "flow.rho",
                       "solver.aero_stiffness"]
    assert len(g["flow.alpha_deg"]) == 11 and g["flow.alpha_deg"][3] == 0.3 and g["flow.alpha_deg"][-1] == 1.0
    assert g["solver.max_iterations"] == [10, 20, 30] and all(type(v) is int for v in g["solver.max_iterations"])
    assert g["flow.speed"] == [8, 10.5, 12]
    assert g["flow.beta_deg"] == [5, 0, -5]
    assert g["flow.rho"] == [1.2]
    assert g["solver.aero_stiffness"] == ["none", "follower"]
    assert parse_grid(["flow.alpha_deg=0:0.3:0.1"])["flow.alpha_deg"] == [0.0, 0.1, 0.2, 0.3]   # float tolerance
    assert parse_grid(["flow.alpha_deg=0:0.35:0.1"])["flow.alpha_deg"] == [0.0, 0.1, 0.2, 0.3]


@pytest.mark.parametrize("item, words", [
    ("flow.alpha_deg", "expected KEY="),
    ("flow.alpha_deg=0:10", "START:STOP:STEP"),
    ("flow.alpha_deg=0:10:0", "must not be zero"),
    ("flow.alpha_deg=0:10:-1", "does not go"),
    ("flow.alpha_deg=0:x:1", "not a number"),
    ("flow.alpha_deg=0:inf:1", "not a finite"),
    ("flow.alpha_deg=1,,2", "empty value"),
    ("flow.alpha_deg=1,1", "repeated"),
    ("flow.alpha_deg=", "no values"),
    ("flow..alpha=1,2", "bad key"),
    ("flow.alpha_deg=0:1e9:1", "too many"),
    ("flow.alpha_deg=0:-1:-2.225073858507203e-309", "too many"),     # found by the campaign: inf values
])
def test_parse_grid_errors_are_one_line(item, words):
    with pytest.raises(CaseError) as info:
        parse_grid([item])
    assert words in str(info.value) and "\n" not in str(info.value)


def test_parse_grid_rejects_a_key_swept_twice():
    with pytest.raises(CaseError, match="swept twice"):
        parse_grid(["flow.alpha_deg=1,2", "flow.alpha_deg=0:4:2"])


def test_grid_order_and_warm_start_chains():
    pts = grid_points({"a": [1, 2], "b": [10, 20, 30]})
    assert [p.values for p in pts] == [(1, 10), (1, 20), (1, 30), (2, 10), (2, 20), (2, 30)]
    assert [p.line for p in pts] == [0, 0, 0, 1, 1, 1] and [p.start for p in pts] == [1, 0, 0, 1, 0, 0]
    pts = grid_points({"a": [1, 2], "b": [10, 20, 30]}, segment=2)
    assert [p.line for p in pts] == [0, 0, 1, 2, 2, 3] and [p.start for p in pts] == [1, 0, 1, 1, 0, 1]


@pytest.mark.parametrize("argv, words", [
    ([CASE, "--set", "flow.alpha_deg=0:10:0", "--csv", "x.csv"], "STEP must not be zero"),
    ([CASE, "--set", "flow.alpha_dge=0:10:5", "--csv", "x.csv"], "alpha_dge"),
    (["no-such-case", "--set", "flow.alpha_deg=0:10:5", "--csv", "x.csv"], "no-such-case"),
    ([CASE, "--set", "flow.alpha_deg=5", "--csv", "x.csv"], "at least one --set"),
    ([CASE, "--set", "flow.alpha_deg=0,5", "--set", "flow.speed=-3", "--csv", "x.csv"], "speed"),
    ([CASE, "--set", "flow.alpha_deg=0,5", "--csv", "x.csv", "--workers", "0"], "at least 1"),
    ([CASE, "--set", "flow.alpha_deg=0,5", "--csv", "x.csv", "--vpp", "v.csv"], "boat-frame"),
    (["mainsail", "--set", "flow.aws=6,8", "--csv", "x.csv", "--vpp", "v.csv"], "awa_deg"),
    ([CASE, "--set", "flow.alpha_deg=0,5"], "--csv"),
    ([CASE, "--set", "flow.alpha_deg=0,5", "--csv", "x.csv", "--workers", "2", "--scheduler", "a"], "not allowed"),
])
def test_cli_bad_input_exits_2_with_one_line(argv, words, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("membrane-wing: error: ") and words in err[0]
    assert not (tmp_path / "x.csv").exists()


def test_resume_refuses_a_csv_of_another_grid(tmp_path):
    out = tmp_path / "s.csv"
    out.write_text("flow.alpha_deg,status,reason\n3,converged,\n")
    with pytest.raises(CaseError, match="not in this grid"):
        run_sweep(CASE, ALPHA, out, overrides=FAST, resume=True)
    out.write_text("flow.speed,status,reason\n3,converged,\n")
    with pytest.raises(CaseError, match="swept keys"):
        run_sweep(CASE, ALPHA, out, overrides=FAST, resume=True)


# ----------------------------------------------------------------------------- sweeps
@pytest.fixture(scope="module")
def reference_csv(tmp_path_factory):
    """The 6-point alpha sweep, in process (the reference for the other backends)."""
    path = tmp_path_factory.mktemp("ref") / "inproc.csv"
    seen = []
    run_sweep(CASE, ALPHA, path, overrides=FAST, progress=lambda done, total, row: seen.append((done, total)))
    assert seen == [(i, 6) for i in range(1, 7)]
    return path


def test_in_process_rows_columns_and_warm_starts(reference_csv):
    text = reference_csv.read_text()
    header = text.splitlines()[0].split(",")
    assert header[0] == "flow.alpha_deg" and header[-2:] == ["status", "reason"]
    for col in ("CL", "CDi", "lift", "drag", "force.x", "force.z", "moment.y", "reaction.root.y",
                "reaction.leading_edge.x", "stress.max_principal", "iterations", "converged"):
        assert col in header
    r = rows(reference_csv)
    assert [float(x["flow.alpha_deg"]) for x in r] == ALPHA["flow.alpha_deg"]
    assert all(x["status"] == "converged" for x in r)
    cl = [float(x["CL"]) for x in r]
    assert all(b > a for a, b in zip(cl, cl[1:]))
    # warm starts: each neighbour converges in no more Newton iterations than a cold solve
    # of the same point, and the chain as a whole in fewer
    from membrane_core.analysis import solve as cold_solve
    from membrane_core.io.case import load_case
    its = [int(x["iterations"]) for x in r]
    cold = [cold_solve(load_case(CASE, FAST + [f"flow.alpha_deg={a}"])).iterations for a in ALPHA["flow.alpha_deg"]]
    assert all(w <= c for w, c in zip(its[1:], cold[1:])), (its, cold)
    assert sum(its[1:]) < sum(cold[1:]), (its, cold)
    # full precision: the CSV round-trips the solve JSON floats
    from membrane_core.analysis import solve
    from membrane_core.io.case import load_case
    d = solve(load_case(CASE, FAST + ["flow.alpha_deg=4.0"])).to_json()
    assert float(r[0]["CL"]) == d["CL"] and float(r[0]["force.y"]) == d["force"][1]


def test_local_cluster_is_byte_identical(reference_csv, tmp_path):
    out = run_sweep(CASE, ALPHA, tmp_path / "cluster.csv", overrides=FAST, workers=2)
    assert out.read_bytes() == reference_csv.read_bytes()


@pytest.fixture
def dask_scheduler(tmp_path):
    """A `dask scheduler` and a `dask worker` (2 processes, 1 thread each) on 127.0.0.1."""
    sched_file = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(sched_file)],
                              env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)]
    try:
        t0 = time.monotonic()
        while not sched_file.exists() or not sched_file.read_text().strip():
            assert time.monotonic() - t0 < 30, "dask scheduler did not start"
            time.sleep(0.1)
        time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        procs.append(subprocess.Popen([sys.executable, "-m", "dask", "worker", address, "--nworkers", "2",
                                       "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1"],
                                      env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                      start_new_session=True))
        from distributed import Client
        with Client(address, timeout="30s") as c:
            c.wait_for_workers(2, timeout=60)
        yield address
    finally:  # the worker (and its worker processes) first, then the scheduler
        for p in reversed(procs):
            _stop_group(p)


def _stop_group(p: subprocess.Popen) -> None:
    for sig, wait in ((signal.SIGTERM, 10), (signal.SIGKILL, 5)):
        try:
            os.killpg(p.pid, sig)
        except ProcessLookupError:
            return
        try:
            p.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue


def test_external_scheduler_is_byte_identical(reference_csv, dask_scheduler, tmp_path):
    out = run_sweep(CASE, ALPHA, tmp_path / "sched.csv", overrides=FAST, scheduler=dask_scheduler)
    assert out.read_bytes() == reference_csv.read_bytes()


def test_failing_points_are_recorded_and_the_sweep_goes_on(tmp_path):
    # speed 0 is a valid case value but no aerodynamic solve; -1 is rejected by the case
    # loader; max_iterations = 1 cannot converge from the flat shape at 10 deg
    out = run_sweep(CASE, {"flow.speed": [0.0, -1.0, 10.0]}, tmp_path / "f.csv",
                    overrides=FAST + ["flow.alpha_deg=10"])
    r = rows(out)
    assert [x["status"] for x in r] == ["invalid", "invalid", "converged"]
    assert "positive" in r[0]["reason"] and r[0]["CL"] == "" and float(r[2]["CL"]) > 0
    out = run_sweep(CASE, {"solver.max_iterations": [1, 60]}, tmp_path / "n.csv",
                    overrides=FAST + ["flow.alpha_deg=10"])
    r = rows(out)
    assert [x["status"] for x in r] == ["not_converged", "converged"] and r[0]["reason"]


def test_interrupted_sweep_resumes_to_the_same_csv(tmp_path):
    """SIGINT a CLI sweep after its first rows, --resume it: the CSV equals an uninterrupted run."""
    sets = ["--set", "mesh.divisions=[10]", "--set", "flow.speed=8,10", "--set", "flow.alpha_deg=4:14:2"]
    full = tmp_path / "full.csv"
    assert main([CASE, *sets, "--csv", str(full), "--no-progress"]) == 0
    part = tmp_path / "part.csv"
    p = subprocess.Popen([sys.executable, "-m", "membrane_core.sweep", CASE, *sets, "--csv", str(part)],
                         env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    while not (part.exists() and len(part.read_text().splitlines()) >= 2):
        assert p.poll() is None and time.monotonic() - t0 < 60, "the sweep wrote no row"
        time.sleep(0.005)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    written = rows(part)
    assert 1 <= len(written) < 12, "the sweep was not interrupted half-way"
    assert written == rows(full)[: len(written)]          # what was written is kept, complete
    assert main([CASE, *sets, "--csv", str(part), "--resume", "--no-progress"]) == 0
    assert part.read_bytes() == full.read_bytes()
    assert not (tmp_path / "part.csv.warm").exists()
    # resuming a finished sweep solves nothing and changes nothing
    assert main([CASE, *sets, "--csv", str(part), "--resume", "--no-progress"]) == 0
    assert part.read_bytes() == full.read_bytes()


def test_resume_in_the_middle_of_a_line_rebuilds_the_warm_start_chain(reference_csv, tmp_path):
    text = reference_csv.read_text().splitlines(keepends=True)
    out = tmp_path / "r.csv"
    # rows 0, 1 and 4 done, and a torn last line as a killed writer leaves it
    out.write_text("".join([text[0], text[1], text[2], text[5]]) + text[6][:20])
    (tmp_path / "r.csv.sweep.json").write_bytes((reference_csv.parent / "inproc.csv.sweep.json").read_bytes())
    run_sweep(CASE, ALPHA, out, overrides=FAST, resume=True)
    assert out.read_bytes() == reference_csv.read_bytes()


def test_resume_continues_a_chain_from_its_saved_warm_start(reference_csv, tmp_path):
    out = tmp_path / "k.csv"

    def stop_after_3(done, total, row):
        if done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(CASE, ALPHA, out, overrides=FAST, progress=stop_after_3)
    assert len(rows(out)) == 3
    saved = list((tmp_path / "k.csv.warm").iterdir())
    assert [f.name for f in saved] == ["0.npz"]
    solved = []
    run_sweep(CASE, ALPHA, out, overrides=FAST, resume=True, progress=lambda d, t, r: solved.append(d))
    assert solved == [4, 5, 6]
    assert out.read_bytes() == reference_csv.read_bytes()
    assert not (tmp_path / "k.csv.warm").exists()


def test_vpp_table_from_a_boat_sweep(tmp_path):
    """Synthetic sweep rows of the mainsail: coefficients on q * reference area, heeling
    force perpendicular to the heeled mast, CE height and heeling arm."""
    keys = ["flow.aws", "flow.awa_deg"]
    cols = keys + ["CL", "CDi", "drive", "side", "heel_moment", "ce_height", "reference_area", "dynamic_pressure",
                   "force.y", "force.z", "status", "reason"]
    data = [["8", "40", "1.2", "0.1", "100", "300", "1800", "6", "29", "39.2", "300", "-50", "converged", ""],
            ["6", "30", "1.0", "0.05", "50", "200", "1200", "6", "29", "22.05", "200", "-30", "converged", ""]]
    src = tmp_path / "s.csv"
    src.write_text("\n".join(",".join(r) for r in [cols] + data) + "\n")
    vpp = write_vpp_table(src, tmp_path / "vpp.csv", "mainsail", ["flow.heel_deg=20"], keys)
    r = rows(vpp)
    assert [(x["aws"], x["awa_deg"]) for x in r] == [("6.0", "30.0"), ("8.0", "40.0")]    # sorted by AWS, AWA
    x = r[1]
    qa = 39.2 * 29
    assert float(x["CX"]) == pytest.approx(100 / qa) and float(x["CY"]) == pytest.approx(300 / qa)
    assert float(x["CL"]) == 1.2 and float(x["CD"]) == 0.1 and float(x["heel_deg"]) == 20
    h = math.radians(20)
    f_heel = 300 * math.cos(h) + 50 * math.sin(h)
    assert float(x["CH"]) == pytest.approx(f_heel / qa)
    assert float(x["heel_arm"]) == pytest.approx(1800 / f_heel) and float(x["ce_height"]) == 6


def test_predict_is_the_secant_along_the_last_axis():
    import numpy as np

    from membrane_core.sweep_point import predict

    x0, x1 = np.zeros((3, 3)), np.ones((3, 3))
    assert predict((), 5.0) is None
    assert predict(((4.0, x1),), 5.0) is x1
    assert np.array_equal(predict(((2.0, x0), (4.0, x1)), 5.0), 1.5 * x1)        # linear in v
    assert predict((("none", x0), ("full", x1)), "follower") is x1              # not numbers: last
    assert predict(((True, x0), (False, x1)), True) is x1


def test_a_bad_warm_start_falls_back_to_a_fresh_start():
    """A start far from the answer (a shape from another regime) is abandoned after its
    iteration budget and the fresh start converges to the same equilibrium."""
    import numpy as np

    from membrane_core.solve import coupled
    from membrane_core.analysis import build_aeroelastic
    from membrane_core.io.case import load_case

    model, mesh = build_aeroelastic(load_case(CASE, FAST + ["flow.alpha_deg=10"]))
    fresh = coupled.solve_coupled(model)
    bad = mesh.nodes.copy()
    bad[:, 2] -= 0.3 * np.sin(np.pi * bad[:, 0])      # the sail bulged to the wrong side
    out = coupled.solve_coupled(model, bad, warm_iterations=3)
    assert out.converged and fresh.converged
    assert np.abs(out.structure.positions - fresh.structure.positions).max() < 1e-6
    # the triangular sail's `follower` tangent: the warm start runs frozen-lattice iterations
    assert out.log and out.log[0].startswith("warm start:") and "not converged in 3 iterations" in out.log[0]
    assert out.iterations == 3 + fresh.iterations


def test_the_command_names_the_points_that_failed(tmp_path, capsys):
    argv = [CASE, "--set", FAST[0], "--set", "flow.alpha_deg=10", "--set", "flow.speed=0,10",
            "--csv", str(tmp_path / "f.csv"), "--no-progress"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "2 points" in out and "(1 not converged)" in out
    assert "invalid: flow.speed=0" in out and "positive" in out


def test_more_workers_than_chains_gets_a_hint(tmp_path, capsys):
    out = run_sweep(CASE, {"flow.alpha_deg": [4.0, 8.0]}, tmp_path / "one.csv", overrides=FAST, workers=2,
                    progress=False)
    assert len(rows(out)) == 2
    err = capsys.readouterr().err
    assert "1 warm-start chain(s) for 2 workers" in err and "--segment" in err


def test_rigid_sweep_matches_rigid_solves(tmp_path):
    from membrane_core.analysis import solve_rigid
    from membrane_core.io.case import load_case

    out = run_sweep(CASE, {"flow.alpha_deg": [4.0, 8.0]}, tmp_path / "r.csv", overrides=FAST, rigid=True,
                    progress=False)
    r = rows(out)
    for row, a in zip(r, (4.0, 8.0)):
        ref = solve_rigid(load_case(CASE, FAST + [f"flow.alpha_deg={a}"]))
        assert row["status"] == "converged" and float(row["CL"]) == ref.CL
        assert row["wrinkled_fraction"] == "" and row["max_displacement"] == "0.0"


# ----------------------------------------------------------------------------- input checks
def test_resume_refuses_other_fixed_overrides_or_another_case_text(reference_csv, tmp_path):
    out = tmp_path / "h.csv"
    run_sweep(CASE, {"flow.alpha_deg": [4.0, 6.0]}, out, overrides=FAST, progress=False)
    header = json.loads((tmp_path / "h.csv.sweep.json").read_text())
    assert header["fixed"] == FAST and header["grid"] == {"flow.alpha_deg": ["4.0", "6.0"]}
    with pytest.raises(CaseError, match="fixed --set overrides"):
        run_sweep(CASE, {"flow.alpha_deg": [4.0, 6.0]}, out, overrides=FAST + ["flow.speed=12"], resume=True)
    with pytest.raises(CaseError, match="the grid"):
        run_sweep(CASE, {"flow.alpha_deg": [4.0, 6.0, 8.0]}, out, overrides=FAST, resume=True)
    with pytest.raises(CaseError, match="--rigid"):
        run_sweep(CASE, {"flow.alpha_deg": [4.0, 6.0]}, out, overrides=FAST, resume=True, rigid=True)
    # the same file name with other contents is another case
    case = tmp_path / "c.toml"
    from membrane_core.io.case import CaseText
    text = CaseText.read(CASE).text
    case.write_text(text)
    out2 = tmp_path / "c.csv"
    run_sweep(str(case), {"flow.alpha_deg": [4.0]}, out2, overrides=FAST, progress=False)
    case.write_text(text + "\n# edited\n")
    with pytest.raises(CaseError, match="case file's contents"):
        run_sweep(str(case), {"flow.alpha_deg": [4.0]}, out2, overrides=FAST, resume=True)
    before = out.read_bytes()
    with pytest.raises(CaseError, match="no .*sweep.json"):
        (tmp_path / "h.csv.sweep.json").unlink()
        run_sweep(CASE, {"flow.alpha_deg": [4.0, 6.0]}, out, overrides=FAST, resume=True)
    assert out.read_bytes() == before                         # refused, the rows untouched


def test_vpp_must_not_overwrite_the_csv(tmp_path, capsys):
    same = str(tmp_path / "s.csv")
    argv = ["mainsail", "--set", "flow.awa_deg=30,40", "--csv", same, "--vpp", same, "--no-progress"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--vpp" in err and "same file as --csv" in err and err.count("\n") == 1
    assert not Path(same).exists()
    assert main(["mainsail", "--set", "flow.awa_deg=30,40", "--csv", str(tmp_path / "a.csv"), "--vpp",
                 str(tmp_path / "no" / "v.csv")]) == 2
    assert "folder" in capsys.readouterr().err and not (tmp_path / "a.csv").exists()


def test_a_relative_case_path_is_solved_from_the_client_not_the_worker_cwd(dask_scheduler, tmp_path, monkeypatch):
    """The workers run in another folder: the case's bytes travel with the task. A decoy of
    the same name in the workers' folder would be solved instead if the path were sent."""
    from membrane_core.io.case import CaseText
    here = tmp_path / "client"
    here.mkdir()
    (here / "wing.toml").write_text(CaseText.read(CASE).text)
    monkeypatch.chdir(here)
    out = run_sweep("wing.toml", {"flow.alpha_deg": [4.0, 6.0]}, tmp_path / "rel.csv", overrides=FAST,
                    scheduler=dask_scheduler, progress=False)
    r = rows(out)
    assert [x["status"] for x in r] == ["converged", "converged"]
    ref = rows(run_sweep(CASE, {"flow.alpha_deg": [4.0, 6.0]}, tmp_path / "ref.csv", overrides=FAST, progress=False))
    assert [x["CL"] for x in r] == [x["CL"] for x in ref]


def test_a_sweep_with_no_workers_ends_with_an_error_not_a_wait(tmp_path):
    from membrane_core.sweep import ClusterError

    sched_file = tmp_path / "scheduler.json"
    p = subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
                          "--no-dashboard", "--scheduler-file", str(sched_file)],
                         env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        t0 = time.monotonic()
        while not sched_file.exists() or not sched_file.read_text().strip():
            assert time.monotonic() - t0 < 30, "dask scheduler did not start"
            time.sleep(0.1)
        time.sleep(0.2)
        t0 = time.monotonic()
        with pytest.raises(ClusterError, match="no dask worker for 2 s, with 2 points"):
            run_sweep(CASE, {"flow.alpha_deg": [4.0, 6.0]}, tmp_path / "w.csv", overrides=FAST,
                      scheduler=str(sched_file), worker_timeout=2.0, progress=False)
        assert time.monotonic() - t0 < 30
        assert (tmp_path / "w.csv").read_text().startswith("flow.alpha_deg")   # the CSV is there to resume
        # the command: one line, exit status 4
        proc = subprocess.run([sys.executable, "-m", "membrane_core", "sweep", CASE, "--set", FAST[0], "--set",
                               "flow.alpha_deg=4,6", "--csv", str(tmp_path / "c.csv"), "--scheduler", str(sched_file),
                               "--worker-timeout", "1", "--no-progress"],
                              env=ENV, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 4, proc.stderr
        assert proc.stderr.count("\n") == 1 and "no dask worker for 1 s" in proc.stderr
    finally:
        _stop_group(p)


def test_a_worker_that_keeps_dying_ends_with_one_line_and_the_rows_kept(tmp_path):
    """Point 1 kills its worker process; with dask's retries used up (allowed-failures 0
    here, 3 by default) the sweep stops with ClusterError and point 0's row stays."""
    import dask

    from membrane_core import sweep, sweep_dask

    def dies_on_point_1(case, overrides, keys, point, prev=None, vtu=False, rigid=False):
        if point.index == 1:
            os._exit(1)
        return sweep.solve_point(case, overrides, keys, point, prev, vtu, rigid)

    grid = {"flow.alpha_deg": [4.0, 6.0]}
    pts = grid_points(grid)          # one chain: point 1 starts after point 0 is solved
    got = []
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with pytest.raises(sweep.ClusterError, match="a worker died while solving grid point 1"):
            sweep_dask.run_on_dask(sweep.CaseText.read(CASE), FAST, list(grid), [(pts, None)],
                                   got.append, 1, None, task=dies_on_point_1)
    assert [r[0] for r in got] == [0] and got[0][1]["status"] == "converged"


def test_mesh_files_travel_with_the_tasks_and_are_part_of_the_header(tmp_path, monkeypatch):
    """A worker without the case's mesh file solves the shipped bytes; --resume refuses
    a sweep whose mesh file changed since."""
    meshio = pytest.importorskip("meshio")
    from membrane_core.io.case_mesh import build_mesh
    from membrane_core.io.case import CaseText, load_case
    from membrane_core.io.mesh import planform
    from membrane_core.sweep import solve_point
    m = planform([[0, 0, 0], [1, 0, 0], [1, 2, 0], [0, 2, 0]], [3, 4])
    meshio.write(tmp_path / "w.vtu", meshio.Mesh(m.nodes, [("triangle", m.triangles)]))
    case = tmp_path / "w.toml"
    case.write_text('[mesh]\nfile = "w.vtu"\n[sets]\nte = { line = [[1, 0, 0], [1, 2, 0]] }\n'
                    '[aero]\ntrailing_edge = "te"\nsymmetry = "y=0"\n')
    out = run_sweep(str(case), {"flow.alpha_deg": [4.0]}, tmp_path / "m.csv", progress=False, rigid=True)
    ref = rows(out)[0]
    assert ref["status"] == "converged"
    shipped = CaseText.read(str(case)).with_files(["w.vtu"])
    (tmp_path / "w.vtu").rename(tmp_path / "gone.vtu")           # the "worker" has no such file
    assert build_mesh(load_case(shipped)).n_elements == m.n_elements
    point = grid_points({"flow.alpha_deg": [4.0]})[0]
    _, row, _, _ = solve_point(shipped, [], ["flow.alpha_deg"], point, rigid=True)
    assert row["status"] == "converged" and row["CL"] == ref["CL"]
    m2 = planform([[0, 0, 0], [1, 0, 0], [1, 2, 0], [0, 2, 0]], [4, 4])
    meshio.write(tmp_path / "w.vtu", meshio.Mesh(m2.nodes, [("triangle", m2.triangles)]))
    with pytest.raises(CaseError, match="mesh files' contents"):
        run_sweep(str(case), {"flow.alpha_deg": [4.0]}, out, resume=True, rigid=True)
