"""Batch runs: seeding, Dask vs serial item by item, resumption, failure isolation, items.

A real Dask LocalCluster (processes, loopback, 2 workers, one thread each) is started once
for the module and used through its address (``scheduler=``); one test starts the default
local cluster of :func:`run_batch` itself.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import cloudpickle
import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from ornithopter.batch import (
    Dispersion,
    identify_plan,
    item_seed,
    make_plan,
    montecarlo_plan,
    run_batch,
)
from ornithopter.batch.items import _child, _shift_com, _vehicle_document
from ornithopter.errors import ModelError, VehicleError

# the item functions below travel to the workers by value (the test module is not importable
# there)
cloudpickle.register_pickle_by_value(sys.modules[__name__])

_VOLATILE = ["wall_time", "warnings"]


# ---------------------------------------------------------------------- cheap items
def mathieu_item(params, context, seed):
    """Floquet monodromy of the Mathieu equation x'' + (a - 2 q cos 2t) x = 0 (period pi),
    plus a seeded random draw (to check the seeding survives the scheduling)."""
    from ornithopter.linear import floquet_multipliers, monodromy

    a, q = float(params["a"]), float(params["q"])

    def A(t):
        return np.array([[0.0, 1.0], [-(a - 2.0 * q * np.cos(2.0 * t)), 0.0]])

    M = monodromy(A, period=math.pi, n_steps=int(context["n_steps"]))
    mu = floquet_multipliers(A, math.pi, int(context["n_steps"]))
    rng = np.random.default_rng(seed)
    return {"trace": float(np.trace(M)), "det": float(np.linalg.det(M)),
            "spectral_radius": float(np.max(np.abs(mu))), "draw": float(rng.standard_normal()),
            "mu_abs": np.sort(np.abs(mu))}


def failing_item(params, context, seed):
    if params["a"] < 0:
        raise ValueError(f"negative a = {params['a']}")
    return mathieu_item(params, context, seed)


def _mathieu_plan(n_a=4, n_q=3, *, fn=mathieu_item, seed=7):
    grid = [{"a": a, "q": q} for a in np.linspace(-0.5, 2.0, n_a) for q in
            np.linspace(0.0, 1.0, n_q)]
    return make_plan(fn, grid, context={"n_steps": 200}, seed=seed, kind="sweep")


@pytest.fixture(scope="module")
def scheduler():
    import dask
    from distributed import LocalCluster

    from ornithopter.batch._core import THREAD_ENV

    with dask.config.set({"distributed.nanny.pre-spawn-environ": dict(THREAD_ENV)}):
        cluster = LocalCluster(processes=True, n_workers=2, threads_per_worker=1,
                               host="127.0.0.1", dashboard_address=None, silence_logs=40)
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close()


def _same(a: pd.DataFrame, b: pd.DataFrame) -> None:
    cols = [c for c in a.columns if c not in _VOLATILE]
    assert sorted(cols) == sorted(c for c in b.columns if c not in _VOLATILE)
    pd.testing.assert_frame_equal(a[cols].reset_index(drop=True),
                                  b[cols].reset_index(drop=True), check_exact=True)


# ---------------------------------------------------------------------- seeding and keys
def test_item_seed_is_numpy_spawning():
    children = np.random.SeedSequence(42).spawn(5)
    for i, child in enumerate(children):
        ent, key = item_seed(42, i)
        mine = np.random.SeedSequence(ent, spawn_key=key)
        assert np.array_equal(mine.generate_state(4), child.generate_state(4))
        grand = child.spawn(3)[2]
        assert np.array_equal(_child(mine, 2).generate_state(4), grand.generate_state(4))


def test_keys_stable_and_order_independent():
    p1 = _mathieu_plan()
    p2 = _mathieu_plan()
    assert p1.keys == p2.keys and len(set(p1.keys)) == len(p1.keys)
    # another master seed or context changes every key
    assert not set(p1.keys) & set(_mathieu_plan(seed=8).keys)
    p3 = make_plan(mathieu_item, [dict(it.params) for it in p1.items],
                   context={"n_steps": 100}, seed=7)
    assert not set(p1.keys) & set(p3.keys)


def test_plan_bad_input():
    with pytest.raises(ModelError):
        make_plan(mathieu_item, [{"a": object()}])
    with pytest.raises(ModelError):
        make_plan(mathieu_item, [{"a": 1.0}], seed=-1)
    # equal parameters are distinct items (their seeds differ)
    assert len(set(make_plan(mathieu_item, [{"a": 1.0}, {"a": 1.0}]).keys)) == 2
    with pytest.raises(ModelError):
        make_plan(mathieu_item, [{"a": float("nan")}])
    with pytest.raises(ModelError):
        make_plan(lambda p, c, s: {}, [{"a": 1.0}])
    with pytest.raises(TypeError):
        make_plan(mathieu_item, [{"a": 1.0}], sed=1)
    with pytest.raises(ModelError):
        run_batch(_mathieu_plan(), out="x", workers=0)
    with pytest.raises(ModelError):
        run_batch(_mathieu_plan(), out="x", scheduler="tcp://127.0.0.1:1", serial=True)


# ---------------------------------------------------------------------- Dask vs serial
def test_dask_equals_serial_item_by_item(tmp_path, scheduler):
    plan = _mathieu_plan()
    ser = run_batch(plan, out=tmp_path / "serial", serial=True)
    par = run_batch(plan, out=tmp_path / "dask", scheduler=scheduler)
    assert ser.n_run == par.n_run == len(plan.items) and par.workers == 2
    assert par.n_failed == 0
    _same(ser.table, par.table)
    t = par.table
    # closed forms: Liouville (tr A = 0, det M = 1); q = 0 is an oscillator (trace 2 cos(pi sqrt a))
    assert np.allclose(t["det"], 1.0, atol=1e-8)
    free = t[t["param_q"] == 0.0]
    a = free["param_a"].to_numpy()
    expect = np.where(a >= 0, 2 * np.cos(math.pi * np.sqrt(np.abs(a))),
                      2 * np.cosh(math.pi * np.sqrt(np.abs(a))))
    assert np.allclose(free["trace"], expect, rtol=1e-7, atol=1e-8)
    # the seeded draw is the item's own stream, whoever ran it
    for it in plan.items:
        row = t[t["key"] == it.key].iloc[0]
        ref = np.random.default_rng(np.random.SeedSequence(7).spawn(it.index + 1)[it.index])
        assert row["draw"] == ref.standard_normal()
    # the files: one part per item, a manifest, the consolidated table
    parts = sorted((tmp_path / "dask" / "parts").glob("*.parquet"))
    assert len(parts) == len(plan.items)
    man = json.loads((tmp_path / "dask" / "manifest.json").read_text())
    assert man["complete"] and man["n_ok"] == len(plan.items)
    assert [i["key"] for i in man["items"]] == list(plan.keys)
    _same(pd.read_parquet(tmp_path / "dask" / "results.parquet"), t)


def test_resume_runs_only_missing_items(tmp_path, scheduler):
    plan = _mathieu_plan()
    out = tmp_path / "run"
    first = run_batch(plan, out=out, scheduler=scheduler)
    # a killed run: 4 parts missing, and a temporary file left mid-write
    gone = [plan.items[i].key for i in (0, 3, 4, 10)]
    for key in gone:
        (out / "parts" / f"{key}.parquet").unlink()
    (out / "parts" / f".{gone[0]}.parquet.x1.tmp").write_bytes(b"PAR1 half")
    (out / "results.parquet").unlink()
    ran = []
    again = run_batch(plan, out=out, scheduler=scheduler, progress=lambda d, n: ran.append(n))
    assert again.n_run == 4 and again.n_skipped == len(plan.items) - 4
    assert ran and set(ran) == {4}
    assert not list((out / "parts").glob("*.tmp"))
    _same(first.table, again.table)
    # nothing missing: nothing runs
    third = run_batch(plan, out=out, serial=True)
    assert third.n_run == 0 and third.n_skipped == len(plan.items)
    # resume=False runs everything
    assert run_batch(plan, out=out, serial=True, resume=False).n_run == len(plan.items)


def worker_state_item(params, context, seed):
    import numba

    return {"numba_threads": numba.get_num_threads(),
            "warmed": "ornithopter.sysid.oem" in sys.modules, "pid": os.getpid()}


def test_workers_are_set_up(tmp_path, scheduler):
    plan = make_plan(worker_state_item, [{"i": i} for i in range(6)],
                     warm=("ornithopter.sysid.oem",))
    t = run_batch(plan, out=tmp_path, scheduler=scheduler).table
    assert (t["numba_threads"] == 1).all() and t["warmed"].all()
    assert t["pid"].nunique() == 2  # both workers took items


def test_failure_is_isolated_and_recorded(tmp_path, scheduler):
    plan = _mathieu_plan(fn=failing_item)
    res = run_batch(plan, out=tmp_path / "f", scheduler=scheduler)
    bad = plan_bad = [it for it in plan.items if it.params["a"] < 0]
    assert res.n_failed == len(bad) == 3 and len(res.ok) == len(plan.items) - 3
    f = res.failed
    assert set(f["error_type"]) == {"ValueError"}
    assert all(m.startswith("negative a = -0.5") for m in f["error_message"])
    assert all("failing_item" in w for w in f["error_where"])
    assert res.ok["trace"].notna().all()
    # a rerun retries only the failed items (they fail again)
    again = run_batch(plan, out=tmp_path / "f", serial=True)
    assert again.n_run == len(plan_bad) and again.n_failed == 3
    keep = run_batch(plan, out=tmp_path / "f", serial=True, retry_failed=False)
    assert keep.n_run == 0


_SLOW_MODULE = textwrap.dedent('''
    import time
    import numpy as np
    from ornithopter.batch import make_plan, run_batch

    def slow_item(params, context, seed):
        time.sleep(0.25)  # a 6 s run: the parent's polling may be starved on a busy machine
        return {"value": float(np.random.default_rng(seed).random())}

    def plan():
        return make_plan(slow_item, [{"i": i} for i in range(24)], seed=3)

    def run(out):
        run_batch(plan(), out=out, serial=True)
''')


def test_interrupt_keeps_finished_items(tmp_path):
    (tmp_path / "slowbatch.py").write_text(_SLOW_MODULE)
    out = tmp_path / "out"
    path = f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"
    env = {**os.environ, "PYTHONPATH": path}
    proc = subprocess.Popen([sys.executable, "-c", "import sys, slowbatch; "
                             "slowbatch.run(sys.argv[1])", str(out)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            # a child of a background job inherits SIGINT ignored: restore it
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.time()
    while time.time() - t0 < 60:
        if len(list((out / "parts").glob("*.parquet"))) >= 3:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _out, err = proc.communicate(timeout=60)
    assert proc.returncode != 0 and b"KeyboardInterrupt" in err
    parts = list((out / "parts").glob("*.parquet"))
    assert 3 <= len(parts) < 24
    for p in parts:  # every part that exists is complete
        assert pq.read_table(p).num_rows == 1
    kept = pd.read_parquet(out / "results.parquet")
    assert len(kept) == len(parts)
    assert not json.loads((out / "manifest.json").read_text())["complete"]
    sys.path.insert(0, str(tmp_path))
    try:
        import slowbatch

        cloudpickle.register_pickle_by_value(slowbatch)
        res = run_batch(slowbatch.plan(), out=out, serial=True)
    finally:
        sys.path.remove(str(tmp_path))
    assert res.n_run == 24 - len(parts) and res.n_skipped == len(parts)
    assert len(res.table) == 24 and (res.table["status"] == "ok").all()


# ---------------------------------------------------------------------- Monte Carlo
def test_dispersion_parse_and_errors():
    d = Dispersion.parse("bodies.fuselage.mass=normal:5%")
    assert d == Dispersion("bodies.fuselage.mass", "normal", 0.05, True)
    assert Dispersion.parse("bodies.fuselage.com[0]=uniform:0.01").scale == 0.01
    for bad in ("mass", "a=gauss:1", "a=normal:-1", "a=normal:x"):
        with pytest.raises(ModelError):
            Dispersion.parse(bad)
    with pytest.raises(ModelError):
        montecarlo_plan(2, dispersions=[Dispersion("bodies.nothing.mass", "normal", 0.1)])
    with pytest.raises(ModelError):
        montecarlo_plan(2, dispersions=[Dispersion("bodies.fuselage.com[7]", "normal", 0.1)])
    with pytest.raises(ModelError):
        montecarlo_plan(0)
    with pytest.raises(VehicleError):
        montecarlo_plan(2, vehicle="/nonexistent/vehicle.toml")
    with pytest.raises(TypeError):
        montecarlo_plan(2, duraton=1.0)


def test_montecarlo_draws_and_local_cluster(tmp_path):
    disp = [Dispersion("bodies.fuselage.mass", "normal", 0.05, relative=True),
            Dispersion("bodies.fuselage.com[0]", "uniform", 0.005),
            Dispersion("surfaces.tail.cn_alpha", "normal", 0.1),
            Dispersion("actuators.flap_drive.time_constant", "uniform", 0.05)]
    plan = montecarlo_plan(3, dispersions=disp, duration=0.25, turbulence=3.0, gust=1.0,
                           gust_start=0.05, seed=11)
    doc = _vehicle_document(None)
    nominal = {"bodies.fuselage.mass": doc["bodies"][0]["mass"],
               "bodies.fuselage.com[0]": doc["bodies"][0]["com"][0],
               "surfaces.tail.cn_alpha": next(s for s in doc["surfaces"]
                                              if s["name"] == "tail")["cn_alpha"],
               "actuators.flap_drive.time_constant": doc["actuators"][0]["time_constant"]}
    for it in plan.items:
        # independent re-derivation: child 0 of the item's spawned seed, draws in order
        rng = np.random.default_rng(np.random.SeedSequence(11).spawn(3)[it.index].spawn(1)[0])
        m = nominal["bodies.fuselage.mass"] * (1 + 0.05 * rng.standard_normal())
        c = nominal["bodies.fuselage.com[0]"] + 0.005 * rng.uniform(-1, 1)
        cn = nominal["surfaces.tail.cn_alpha"] + 0.1 * rng.standard_normal()
        tau = nominal["actuators.flap_drive.time_constant"] + 0.05 * rng.uniform(-1, 1)
        assert list(it.params.values()) == [m, c, cn, tau]
    ser = run_batch(plan, out=tmp_path / "s", serial=True)
    par = run_batch(plan, out=tmp_path / "p", workers=2)  # the default LocalCluster
    assert par.workers == 2 and par.n_failed == 0
    _same(ser.table, par.table)
    t = par.table
    # different turbulence/sensor streams and vehicles give different flights
    assert t["airspeed_final"].nunique() == 3 and t["gyro_y_amplitude"].nunique() == 3
    assert np.all(np.abs(t["airspeed_mean"] - 8.0) < 2.0)


def test_montecarlo_item_failure_is_recorded(tmp_path):
    # a negative mass is a bad vehicle: that item fails with VehicleError, the others fly
    disp = [Dispersion("bodies.tail.mass", "uniform", 0.02)]  # negative when xi < -1/2
    for seed in range(50):  # a master seed whose 3 draws include both kinds
        plan = montecarlo_plan(3, dispersions=disp, duration=0.05, sensors=False, seed=seed)
        neg = [it.index for it in plan.items if it.params["bodies.tail.mass"] < 0]
        if 0 < len(neg) < 3:
            break
    res = run_batch(plan, out=tmp_path, serial=True)
    assert set(res.failed["index"]) == set(neg)
    assert set(res.failed["error_type"]) == {"VehicleError"}
    assert len(res.ok) == 3 - len(neg)


def test_com_shift_moves_composite_com():
    from ornithopter.multibody import MultibodySystem
    from ornithopter.vehicle.loader import vehicle_from_dict

    doc = _vehicle_document(None)
    p = np.zeros(7 + 4)
    p[3] = 1.0
    c0 = MultibodySystem(vehicle_from_dict(doc)).mass_properties(p).com
    c1 = MultibodySystem(vehicle_from_dict(_shift_com(doc, 0.02))).mass_properties(p).com
    assert np.allclose(c1 - c0, [0.02, 0.0, 0.0], atol=1e-12)


# ---------------------------------------------------------------------- identification
def _synthetic_logs(folder: Path, theta, n_logs=3, seed=0):
    from ornithopter.data import write_log
    from ornithopter.log import FlightLog

    rng = np.random.default_rng(seed)
    folder.mkdir()
    t = np.arange(0.0, 4.0, 0.01)
    for k in range(n_logs):
        alpha = 0.1 * np.sin(2 * np.pi * 0.7 * t + k) + 0.02 * rng.standard_normal(t.size)
        q = 0.5 * np.cos(2 * np.pi * 1.3 * t + 2 * k) + 0.05 * rng.standard_normal(t.size)
        de = 0.1 * np.sign(np.sin(2 * np.pi * 0.4 * t + k))
        qdot = theta[0] + theta[1] * alpha + theta[2] * q + theta[3] * de \
            + 0.05 * rng.standard_normal(t.size)
        log = FlightLog(t, {"alpha": alpha, "q": q, "elevator": de, "qdot": qdot},
                        units={"qdot": "rad/s^2"})
        write_log(log, folder / f"flight{k}.parquet")
    (folder / "broken.csv").write_text("t,alpha\n0,1\n0.01,abc,3\n")


def test_identify_folder(tmp_path, scheduler):
    theta = np.array([0.3, -12.0, -2.5, -30.0])
    _synthetic_logs(tmp_path / "logs", theta)
    plan = identify_plan(tmp_path / "logs", output="qdot", regressors=("1", "alpha", "q",
                                                                       "elevator"),
                         method="lesq")
    assert [it.params["file"] for it in plan.items] == ["broken.csv", "flight0.parquet",
                                                         "flight1.parquet", "flight2.parquet"]
    par = run_batch(plan, out=tmp_path / "out", scheduler=scheduler)
    ser = run_batch(plan, out=tmp_path / "out_s", serial=True)
    _same(ser.table, par.table)
    assert par.n_failed == 1 and par.failed["param_file"][0] == "broken.csv"
    assert par.failed["error_type"][0] == "LogError"
    ok = par.ok
    for j, name in enumerate(("1", "alpha", "q", "elevator")):
        err = np.abs(ok[f"theta_{name}"] - theta[j]) / ok[f"std_err_corrected_{name}"]
        assert np.all(err < 4.5), (name, err)
    assert np.all(ok["r2"] > 0.99)
    # stepwise finds the same three terms (and the bias)
    sw = run_batch(identify_plan(tmp_path / "logs", pattern="flight*"), out=tmp_path / "sw",
                   serial=True)
    assert sw.n_failed == 0 and len(sw.table) == 3
    for sel in sw.table["selected"]:
        assert {"alpha", "q", "elevator"} <= set(sel.split(",")), sel
    # a changed file gets a new key: only it runs again
    from ornithopter.data import read_log, write_log

    log = read_log(tmp_path / "logs" / "flight1.parquet")
    write_log(log.slice(0.0, 3.0), tmp_path / "logs" / "flight1.parquet")
    again = run_batch(identify_plan(tmp_path / "logs", method="lesq",
                                    regressors=("1", "alpha", "q", "elevator")),
                      out=tmp_path / "out", serial=True)
    assert again.n_run == 2  # the changed file and the (again failing) broken one
    assert again.table.loc[again.table["param_file"] == "flight1.parquet",
                           "n_samples"].iloc[0] == 301


def test_identify_bad_input(tmp_path):
    from ornithopter.errors import LogError

    with pytest.raises(LogError):
        identify_plan(tmp_path / "none")
    with pytest.raises(LogError):
        identify_plan(tmp_path)  # no logs
    with pytest.raises(ModelError):
        identify_plan(tmp_path, method="magic")
    with pytest.raises(ModelError):
        identify_plan(tmp_path, regressors=("1", "q"))  # stepwise has its own bias


# ---------------------------------------------------------------------- stability sweep
def test_sweep_item_trims_at_the_frequency_and_excludes_neutral_multipliers(tmp_path):
    pytest.importorskip("ornithopter.linear.linearization")
    import ornithopter as orn
    from ornithopter.batch import sweep_plan

    # 0.2 Hz faster than the default's level trim at 8 m/s
    f = round(orn.trim(orn.FlightModel(), n_steps=64).frequency + 0.2, 3)
    plan = sweep_plan(airspeeds=[8.0], frequencies=[f], com_shifts=[0.0, -0.01],
                      n_steps=64)
    res = run_batch(plan, out=tmp_path, serial=True)
    assert res.n_failed == 0, res.failed[["error_type", "error_message"]].to_string()
    t = res.table
    # the climb angle was solved so that the orbit flaps at the requested frequency
    assert np.allclose(t["frequency"], f, atol=1e-4)
    assert np.all(t["climb"] > 0.0)  # faster flapping than level flight at 8 m/s: a climb
    assert np.all(t["trim_residual"] < 1e-6)
    for _, row in t.iterrows():
        names = set(row["neutral"].split(","))
        assert {"north", "east", "altitude", "heading"} <= names
        mu = np.asarray(row["multipliers_abs"])
        assert len(mu) == 18 and np.all(np.diff(mu) <= 0)
        # the spectral radius is one of the moduli, below the neutral ones (|mu| ~ 1 kept
        # apart) when the orbit is stable
        sr = row["spectral_radius"]
        assert np.any(np.isclose(mu, sr, rtol=0, atol=1e-12)) and sr <= mu[0]
        assert np.sum(mu > sr + 1e-12) <= row["n_neutral"]
        assert row["stable"] == (row["spectral_radius"] < 1.0)
    # moving the CoM aft changes the dynamics (a different orbit and multipliers)
    assert t["spectral_radius"].iloc[0] != t["spectral_radius"].iloc[1]


def test_montecarlo_from_the_nominal_trim(tmp_path):
    from ornithopter.linear.periodic_trim import trim
    from ornithopter.sim.flight import FlightModel

    tr = trim(FlightModel(), airspeed=8.0)
    # no dispersion, still air: the flight stays on the periodic orbit (airspeed, climb)
    plan = montecarlo_plan(2, duration=0.5, airspeed=8.0, trimmed=True, sensors=False,
                           dispersions=[Dispersion("bodies.fuselage.mass", "normal", 0.0)])
    assert np.allclose(plan.context["x0"], tr.state0)
    assert plan.context["controls"] == pytest.approx(dict(tr.controls))
    t = run_batch(plan, out=tmp_path, serial=True).table
    assert (t["status"] == "ok").all()
    assert np.allclose(t["airspeed_mean"], 8.0, atol=0.05)
    assert np.all(np.abs(t["altitude_change"]) < 0.05)
    assert np.all(np.abs(t["pitch_final"] - t["pitch_mean"]) < 0.3)
