"""The end-to-end job (ornithopter.pipeline): each stage checked against something outside
the pipeline — the simulation's true parameters, the true attitude, the nonlinear model's
response — and the isolation of failing stages."""

from __future__ import annotations

import numpy as np
import pytest

import ornithopter as orn
from ornithopter.errors import ModelError
from ornithopter.pipeline import STAGES, PipelineResult, run_pipeline


@pytest.fixture(scope="module")
def result() -> PipelineResult:
    seen: list[tuple[str, float]] = []
    res = run_pipeline(quick=True, seed=0, progress=lambda k, t, f: seen.append((k, f)))
    res_progress = {k for k, _ in seen}
    assert res_progress == {k for k, _ in STAGES}
    return res


def test_every_stage_ran(result: PipelineResult) -> None:
    assert [s.key for s in result.stages] == [k for k, _ in STAGES]
    bad = [(s.key, s.status, s.message) for s in result.stages if not s.ok]
    assert bad == []


def test_mass_variation_matches_direct_mass_properties(result: PipelineResult) -> None:
    v = result.value("vehicle")
    from ornithopter.vehicle.analysis import stroke_positions

    sys_ = orn.MultibodySystem(v.vehicle)
    k = 7  # any sample of the stroke
    mp = sys_.mass_properties(stroke_positions(v.vehicle, float(v.variation.phase[k])))
    np.testing.assert_allclose(v.variation.com[k], mp.com, atol=1e-12)
    assert v.total_mass == pytest.approx(float(mp.mass), rel=1e-12)


def test_strokes_match_the_simulated_flapping_frequency(result: PipelineResult) -> None:
    log = result.value("flight").log
    st = result.value("processing").strokes
    # each detected stroke's frequency vs the drive state averaged over that stroke
    f_true = [np.mean(log["flap_freq"][(log.t >= a) & (log.t < a + p)])
              for a, p in zip(st.t_start, st.period)]
    np.testing.assert_allclose(st.frequency, f_true, rtol=0.02)


def test_attitude_estimate_close_to_truth(result: PipelineResult) -> None:
    p = result.value("processing")
    err = np.degrees(p.attitude_error)
    assert np.sqrt(np.mean(err[err.size // 2:] ** 2)) < 5.0


def test_identified_actuators_match_the_truth(result: PipelineResult) -> None:
    models = {m.key: m for m in result.value("identification").models}
    drive, servo = models["drive"], models["servo"]
    fm = orn.FlightModel()
    veh_drive = fm.actuators.drive
    np.testing.assert_allclose(drive.truth, [veh_drive.gain, veh_drive.offset,
                                             veh_drive.time_constant])
    elev = next(s for s in fm.actuators.servos if s.input == "elevator")
    np.testing.assert_allclose(servo.truth, [elev.natural_frequency, elev.damping_ratio])
    # within 5 % and 6 Cramér-Rao bounds of the true values (4 s of flight)
    for m in (drive, servo):
        for est, se, true in zip(m.estimates, m.std_err, m.truth):
            if true != 0:
                assert abs(est - true) < 0.05 * abs(true), (m.key, est, true)
            assert abs(est - true) < 6 * se + 1e-3, (m.key, est, se, true)
    assert drive.r2 > 0.9 and servo.r2 > 0.99
    # the drive's measured output is the stroke-mean frequency: 1 / period of each stroke
    st = result.value("processing").strokes
    f_meas = np.sort(drive.measured)
    assert np.median(f_meas) == pytest.approx(np.median(st.frequency), rel=0.02)


def test_wing_regression_predicts_unseen_data(result: PipelineResult) -> None:
    models = {m.key: m for m in result.value("identification").models}
    for key in ("wing_CZ", "wing_Cm"):
        m = models[key]
        # measured/predicted are the validation part of the record (not used in the fit)
        resid = m.measured - m.predicted
        assert np.sqrt(np.mean(resid**2)) < 0.6 * np.std(m.measured), key
    # the Z force from the inverse dynamics follows the simulation's own aerodynamic Z force
    # of the whole vehicle (a second derivation: the strip model's output); the tail's share
    # of the Z force is small (of the pitching moment it is not, so Cm is not compared)
    m = models["wing_CZ"]
    log = result.value("flight").log
    ref = orn.FlightModel().vehicle.reference
    i = np.searchsorted(log.t, m.t)
    qbar = 0.5 * log["rho"][i] * log["airspeed"][i] ** 2
    total = log["aero_fz"][i] / (qbar * ref["area"])
    assert np.corrcoef(total, m.measured)[0, 1] > 0.95


def test_tail_polynomial_beats_the_balance_noise(result: PipelineResult) -> None:
    models = {m.key: m for m in result.value("identification").models}
    from ornithopter.sysid.workflows import wind_tunnel_sweep

    data = wind_tunnel_sweep(result.value("vehicle").vehicle, seed=result.seed)
    for key, j in (("tail_CZ", 2), ("tail_Cm", 4)):
        m = models[key]
        true = np.asarray(data.true_coefficients)[:, j]
        # the identified polynomial is close to the noise-free truth (a few noise levels)
        noise = np.sqrt(np.mean((m.measured - true) ** 2))
        assert np.sqrt(np.mean((m.predicted - true) ** 2)) < 5 * noise
        assert m.r2 > 0.98


def test_trim_amplitudes_from_the_orbit(result: PipelineResult) -> None:
    t = result.value("trim")
    tr = t.trim
    assert tr.residual.norm < 1e-6
    o = tr.orbit
    assert t.pitch_rate_amplitude == pytest.approx(0.5 * np.ptp(o["gyro_y"]))
    assert t.heave_amplitude > 5.0  # strongly periodic heave (book: up to 46.1 m/s^2)


def test_periodic_lqr_stabilises_the_nonlinear_model(result: PipelineResult) -> None:
    c = result.value("control")
    assert c.periodic.spectral_radius < 1.0
    cl = result.value("closed_loop")
    # the real test: the nonlinear model returns to the orbit under the periodic LQR
    assert cl.final_error["periodic LQR"] < 0.1
    assert cl.final_error["periodic LQR"] < cl.final_error["open loop"]


def test_log_mode_runs_processing_and_identification(result: PipelineResult, tmp_path) -> None:
    path = tmp_path / "flight.parquet"
    orn.write_log(result.value("flight").log, path)
    res = run_pipeline(log=path, seed=0)
    assert [s.key for s in res.stages] == ["processing", "identification"]
    assert all(s.ok for s in res.stages)
    a = {m.key: m for m in res.value("identification").models}["drive"]
    b = {m.key: m for m in result.value("identification").models}["drive"]
    np.testing.assert_allclose(a.estimates, b.estimates, rtol=1e-6)


def test_a_failing_stage_is_reported_and_the_rest_continue(tmp_path) -> None:
    # a log without wing-angle, IMU or actuator channels: processing fails (no strokes),
    # identification skips each model with the reason; nothing raises
    t = np.arange(0.0, 2.0, 0.01)
    log = orn.FlightLog(t, {"u": np.full_like(t, 5.0)})
    res = run_pipeline(log=log)
    assert res["processing"].status == "failed"
    assert res["processing"].message
    ident = res["identification"]
    assert ident.ok and ident.value.models == ()
    assert any(s.startswith("flapping drive: the log has no throttle")
               for s in ident.value.skipped)


def test_bad_arguments() -> None:
    with pytest.raises(ModelError):
        run_pipeline(seed=-1)
    with pytest.raises(ModelError):
        run_pipeline(vehicle=3.0)
    with pytest.raises(TypeError):
        run_pipeline(quik=True)
