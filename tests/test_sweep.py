"""Sweeps: samplers, the table, resumability and the same table on every backend."""

from __future__ import annotations

import time

import numpy as np
import pyarrow.parquet as pq
import pytest

from hrcr.sweep import (
    builtin_sweeps,
    latin_hypercube,
    load_spec,
    read_table,
    run_sweep,
    spec_from_text,
    summarize,
)

SPEC = """
[sweep]
name = "test"
scenarios = ["step"]
controllers = ["pid", "smc"]
sampler = "lhs"
n_samples = 3
seed = 1
chunk_size = 2

[scenario]
t_final_s = 1.0

[parameters]
"plant.mass_scale" = { low = 0.8, high = 1.2 }
"load.tip_payload_kg" = { low = 0.0, high = 0.1 }
"""


@pytest.fixture(scope="module")
def spec():
    return spec_from_text(SPEC)


@pytest.fixture(scope="module")
def reference_table(spec, tmp_path_factory):
    return run_sweep(spec, tmp_path_factory.mktemp("sw") / "ref.parquet")


def test_samplers_cover_their_ranges():
    lhs = spec_from_text(SPEC.replace("n_samples = 3", "n_samples = 10"))
    s = lhs.samples()
    assert s.shape == (10, 2)
    # Latin hypercube: one sample in each tenth of every range
    bins = np.floor((s[:, 0] - 0.8) / 0.4 * 10).astype(int)
    assert sorted(bins) == list(range(10))
    grid = spec_from_text(SPEC.replace('sampler = "lhs"', 'sampler = "grid"').replace(
        '{ low = 0.0, high = 0.1 }', '{ values = [0.0, 0.05] }').replace(
        '{ low = 0.8, high = 1.2 }', '{ low = 0.8, high = 1.2, n = 3 }'))
    assert grid.samples().shape == (6, 2)
    assert len(grid.runs()) == 12
    rnd = spec_from_text(SPEC.replace('"lhs"', '"random"'))
    assert np.all((rnd.samples()[:, 0] >= 0.8) & (rnd.samples()[:, 0] <= 1.2))


@pytest.mark.parametrize(("n", "d", "seed"), [(1, 1, 0), (1, 4, 0), (10, 2, 1), (32, 3, 7),
                                            (257, 5, 123456789)])
def test_latin_hypercube_is_scipys(n, d, seed):
    """The sweep's Latin hypercube (written out to spare importing scipy.stats) gives
    SciPy's samples exactly, and is a Latin hypercube: one sample per stratum per axis."""
    from scipy.stats import qmc

    u = latin_hypercube(n, d, seed)
    np.testing.assert_array_equal(u, qmc.LatinHypercube(d=d, seed=seed).random(n))
    assert u.shape == (n, d) and np.all((u >= 0) & (u < 1))
    for j in range(d):
        assert sorted(np.floor(u[:, j] * n).astype(int)) == list(range(n))


def test_bad_keys_name_themselves():
    with pytest.raises(ValueError, match=r"plant\.sections\.7"):
        spec_from_text(SPEC.replace('"load.tip_payload_kg"', '"plant.sections.7.disk_mass_kg"'))
    with pytest.raises(ValueError, match="sampler"):
        spec_from_text(SPEC.replace('"lhs"', '"sobol"'))
    with pytest.raises(ValueError, match="nonsense"):
        spec_from_text(SPEC.replace('"load.tip_payload_kg"', '"nonsense.x_kg"'))


def test_table_rows_metadata_and_physics(spec, reference_table, tmp_path):
    t = reference_table
    assert t.num_rows == len(spec.runs()) == 6
    assert t.column("run_id").to_pylist() == list(range(6))
    assert set(t.column("status").to_pylist()) == {"ok"}
    # the rows are the runs: a heavier plant than the model leaves the SMC's θ1 behind
    rows = [r for r in t.to_pylist() if r["controller"] == "smc"]
    err = [r["theta1.steady_state_error_deg"] for r in rows]
    assert all(e is not None and e > 0 for e in err)
    out = tmp_path / "x.parquet"
    run_sweep(spec, out)
    _, meta = read_table(out)
    assert meta["digest"] == spec.digest
    assert "plant.mass_scale" in meta["spec"]
    assert meta["provenance"]["hrcr_version"]


def test_resume_skips_finished_rows(spec, reference_table, tmp_path):
    out = tmp_path / "r.parquet"
    calls = []
    run_sweep(spec, out, progress=lambda d, n: calls.append(d))
    assert calls == [0, 2, 4, 6]
    # a rerun runs nothing
    calls.clear()
    t = run_sweep(spec, out, progress=lambda d, n: calls.append(d))
    assert calls == [6]
    assert t.equals(reference_table)
    # an interrupted sweep: keep one finished chunk file only, resume from it
    parts = out.with_name(out.name + ".parts")
    parts.mkdir()
    pq.write_table(pq.read_table(out).slice(0, 2), parts / "chunk-000000000.parquet")
    out.unlink()
    calls.clear()
    t = run_sweep(spec, out, progress=lambda d, n: calls.append(d))
    assert calls == [2, 4, 6]
    assert t.equals(reference_table)
    # another spec may not reuse the file …
    other = spec_from_text(SPEC.replace("seed = 1", "seed = 2"))
    with pytest.raises(ValueError, match="another sweep spec"):
        run_sweep(other, out)
    # … unless it replaces stale tables (hrcr reproduce's robustness section, rerun into
    # a folder an earlier version wrote): it moves them aside, deleting nothing, and
    # runs every row of its own; a chunk of the old spec goes aside with the file
    import warnings

    from hrcr.sweep import StaleTableWarning

    pq.write_table(pq.read_table(out).slice(0, 2), parts / "chunk-000000000.parquet")
    calls.clear()
    with pytest.warns(StaleTableWarning, match="moved aside"):
        t = run_sweep(other, out, replace_stale=True, progress=lambda d, n: calls.append(d))
    assert calls == [0, 2, 4, 6] and not t.equals(reference_table)
    assert read_table(out)[1]["digest"] == other.digest
    aside = sorted(p.name for p in tmp_path.glob("r.parquet*.stale-*"))
    assert len(aside) == 2 and not parts.exists()
    old_file = tmp_path / next(a for a in aside if a.startswith("r.parquet.stale-"))
    assert pq.read_table(old_file).equals(reference_table)  # the old file, intact
    calls.clear()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        run_sweep(other, out, replace_stale=True, progress=lambda d, n: calls.append(d))
    assert calls == [6]  # its own rows are resumed, not replaced
    # a Parquet file no sweep wrote is moved aside too, never deleted
    foreign = tmp_path / "f.parquet"
    pq.write_table(pq.read_table(out).slice(0, 1).replace_schema_metadata({}), foreign)
    with pytest.warns(StaleTableWarning):
        run_sweep(other, foreign, replace_stale=True)
    assert len(list(tmp_path.glob("f.parquet.stale-none*"))) == 1


def test_processes_backend_gives_the_same_table(spec, reference_table, tmp_path):
    t = run_sweep(spec, tmp_path / "p.parquet", backend="processes", workers=2)
    assert t.equals(reference_table)


def test_dask_local_cluster_gives_the_same_table(spec, reference_table, tmp_path):
    pytest.importorskip("distributed")
    t = run_sweep(spec, tmp_path / "d.parquet", backend="dask", workers=2)
    assert t.equals(reference_table)


def test_dask_existing_scheduler_gives_the_same_table(spec, reference_table, tmp_path):
    """An existing cluster (here one worker with two threads, on loopback, reached by its
    address as ``--scheduler`` reaches one): the same table as the local backend."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        t = run_sweep(spec, tmp_path / "e.parquet", backend="dask",
                      scheduler=cluster.scheduler_address)
    assert t.equals(reference_table)


def test_summary_per_controller(reference_table):
    s = summarize(reference_table)
    assert set(s["step"]) == {"pid", "smc"}
    assert s["step"]["smc"]["runs"] == 3
    assert 0.0 <= s["step"]["smc"]["failure_rate"] <= 1.0


@pytest.mark.parametrize("name", builtin_sweeps())
def test_builtin_uncertainty_sweeps_parse(name):
    spec = load_spec(name)
    assert {s for s, _, _ in spec.scenarios} == {"step", "circle", "sine", "helix"}
    assert set(spec.controllers) == {"pid", "flc", "smc"}
    assert spec.dob == (False, True)


@pytest.mark.parametrize(("name", "step", "method"), [
    ("mass", 5e-3, "dopri5"), ("stiffness", 5e-3, "dopri5"), ("payload", 5e-3, "dopri5"),
    ("disturbance_constant", 5e-3, "dopri5"), ("disturbance_sine", 5e-3, "dopri5"),
    ("delay", 1e-3, "rk4"), ("noise", 5e-3, "rk4"), ("fidelity", 5e-5, "rk4")])
def test_builtin_sweeps_step_their_runs_as_before(name, step, method, monkeypatch):
    """Every run of the built-in sweeps keeps the step (for dopri5: the rows' spacing) it
    had when the scenario files set none and the controllers' default was 5 ms: the
    files' 5 ms fitted to a 1 kHz sensor (delay) and to the 10 Hz observer (5 ms:
    unchanged); the fidelity sweep's own 0.05 ms taken as right for its 2-arc plant (no
    stable-step computation, which would compile the closed loop's right-hand side on a
    first hrcr reproduce). The continuous-time sweeps integrate with dopri5, the sampled
    ones (noise, delay) and the stiff 2-arc plant with RK4."""
    import hrcr.simulate
    from hrcr.sweep import _build

    def refuse(*_):
        raise AssertionError("the stable step was computed")

    monkeypatch.setattr(hrcr.simulate, "_stable_step", refuse)
    assert set(builtin_sweeps()) == {"mass", "stiffness", "payload", "disturbance_constant",
                                     "disturbance_sine", "delay", "noise", "fidelity"}
    spec = load_spec(name)
    assert spec.fixed_step == (name == "fidelity")
    coords = spec.coordinates[0]
    vals = spec.samples()[0]
    for dob in spec.dob:
        for scen in ("step", "circle"):
            for ctrl in spec.controllers:
                built = _build(spec, scen, ctrl, dob, vals, spec.seeds[0], coords,
                               reference=False)
                assert built[-1] == pytest.approx(step, rel=1e-12)
                assert built[6].method == method


def test_a_dopri5_sweeps_rows_are_its_single_runs(tmp_path):
    """A sweep with [scenario] method = "dopri5" runs each case as simulate does (the same
    metrics to the last bit)."""
    from hrcr.controllers import make
    from hrcr.metrics import result_step_metrics
    from hrcr.robot import ContinuumRobot
    from hrcr.scenario import load_scenario, scale_robot
    from hrcr.simulate import simulate
    from hrcr.studies import reference_for

    text = SPEC.replace("t_final_s = 1.0", 't_final_s = 1.0\nmethod = "dopri5"')
    spec = spec_from_text(text)
    table = run_sweep(spec, tmp_path / "d.parquet").to_pylist()
    sc = load_scenario("step").with_duration(1.0)
    model = sc.robot_model()
    ref, q0 = reference_for(sc, model)
    for row in table[:2]:
        assert row["status"] == "ok"
        plant = ContinuumRobot(scale_robot(sc.robot, row["plant.mass_scale"]))
        from hrcr.loads import TipPayload

        loads = [TipPayload(mass=row["load.tip_payload_kg"])]
        res = simulate(plant, make(row["controller"], model), ref, t_final=1.0, dt=5e-3,
                       q0=q0, loads=loads, method="dopri5")
        m = result_step_metrics(res)
        for c in ("theta1", "phi2"):
            for k in ("overshoot_pct", "steady_state_error_deg"):
                assert row[f"{c}.{k}"] == m[c][k]
        assert row["peak_torque_Nm"] == float(np.max(np.abs(res.tau)))


def test_threads_backend_stops_at_the_first_error(monkeypatch):
    """Two chunks at a time: a finished chunk is written at once, a failing chunk's error
    is raised, and the chunks not yet started are cancelled (numba's thread count is
    passed on, since it is per thread)."""
    import threading

    import hrcr.sweep as sw

    started, lock = [], threading.Lock()
    first_written = threading.Event()

    def fake_chunk(spec, ids, threads=None):
        with lock:
            started.append(ids[0])
        assert threads is not None and threads >= 1
        if ids[0] == 2:
            first_written.wait(5)  # fail once chunk 0's rows are written
            raise RuntimeError("chunk 2 failed")
        if ids[0] >= 4:
            time.sleep(1.0)  # still running when chunk 2 fails
        return {"run_id": list(ids)}

    def finished(ids, cols):
        written.append(cols["run_id"])
        if ids[0] == 0:
            first_written.set()

    monkeypatch.setattr(sw, "run_chunk", fake_chunk)
    chunks = [[k, k + 1] for k in range(0, 40, 2)]
    written = []
    with pytest.raises(RuntimeError, match="chunk 2 failed"):
        sw._run_threads(None, chunks, finished)
    assert written[0] == [0, 1]
    assert [2, 3] not in written
    assert len(started) <= 4 < len(chunks)  # the chunks not yet started were cancelled


def test_chunk_tables_are_joined_in_run_order():
    """A sweep's table is its chunks' tables ordered by run_id: chunks of consecutive runs
    are put in order without sorting rows (pyarrow.compute is slow to import), any
    other mix (chunks whose runs interleave) is sorted row by row."""
    import pyarrow as pa

    from hrcr.sweep import _ordered

    def t(ids):
        return pa.table({"run_id": pa.array(ids, pa.int64()),
                         "x": pa.array([float(i) for i in ids])})

    out = _ordered([t([4, 5]), t([0, 1]), t([]), t([2, 3])])
    assert out.column("run_id").to_pylist() == [0, 1, 2, 3, 4, 5]
    assert out.column("x").to_pylist() == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    mixed = _ordered([t([1, 3]), t([0, 2])])
    assert mixed.column("run_id").to_pylist() == [0, 1, 2, 3]
    assert mixed.column("x").to_pylist() == [0.0, 1.0, 2.0, 3.0]
    assert _ordered([t([])]).num_rows == 0
    # the chunks of consecutive runs are joined without pyarrow.compute (its import is
    # what the fast path saves; Table.sort_by imports it)
    import subprocess
    import sys

    code = ("import sys, pyarrow as pa\n"
            "from hrcr.sweep import _ordered\n"
            "t = lambda ids: pa.table({'run_id': pa.array(ids, pa.int64())})\n"
            "assert _ordered([t([2, 3]), t([0, 1])]).column('run_id').to_pylist() == "
            "[0, 1, 2, 3]\n"
            "print('pyarrow.compute' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False", out.stdout + out.stderr
