"""Our UKF and KF kernels against filterpy 2.0.0 on the same models and data (to 1e-9).

filterpy 2.0.0's UnscentedKalmanFilter re-draws the sigma points after predict, so
its innovation covariance includes Q: the form our kernel implements.
"""

import numpy as np
import pytest

from _plant import drive, trained_model
from vids.model.features import unified_pedal
from vids.model.inputs import INPUTS, MAX_LAG
from vids.model.transition import LearnedDynamics, PhysicsDynamics
from vids.pipeline import kernel as K

filterpy = pytest.importorskip("filterpy")
from filterpy.kalman import KalmanFilter, MerweScaledSigmaPoints, UnscentedKalmanFilter  # noqa: E402


def _setup():
    model = trained_model()
    tr = drive(30.0, seed=7)
    out = model.detect(tr, method="ukf-mlp", adapt=False)
    return model, tr, out


def _run_filterpy_ukf(model, tr):
    dyn = LearnedDynamics(model.theta, model.hidden, model.normaliser, model.yaw, model.lead)
    fit = model.methods["ukf-mlp"]
    pts = MerweScaledSigmaPoints(3, alpha=model.points.alpha, beta=model.points.beta, kappa=model.points.kappa_)
    ukf = UnscentedKalmanFilter(3, 3, model.sample_interval, hx=lambda x: x,
                                fx=lambda x, dt, T, B, S, H: dyn.transition(x, T, B, S, dt, H), points=pts)
    ukf.Q, ukf.R = fit.process_noise.copy(), fit.measurement_noise.copy()
    z = tr[["speed", "yaw_rate", "accel"]].to_numpy()
    c = tr[["throttle", "brake", "steer"]].to_numpy()
    ukf.x, ukf.P = z[0].copy(), fit.initial_cov.copy()
    res, nis, post = [np.zeros(3)], [0.0], [z[0].copy()]
    for k in range(1, len(z)):
        history = [c[max(k - 1 - m, 0)] for m in range(1, MAX_LAG + 1)]  # for inputs with a lag (vids.model.inputs)
        ukf.predict(T=c[k - 1, 0], B=c[k - 1, 1], S=c[k - 1, 2], H=history)
        ukf.update(z[k])
        res.append(ukf.y.copy())
        nis.append(float(ukf.y @ ukf.SI @ ukf.y))
        post.append(ukf.x.copy())
    return np.array(res), np.array(nis), np.array(post)


def test_ukf_matches_filterpy():
    model, tr, out = _setup()
    res, nis, _ = _run_filterpy_ukf(model, tr)
    ours = out[["r_speed", "r_yaw_rate", "r_accel"]].to_numpy()
    np.testing.assert_allclose(ours, res, rtol=0, atol=1e-9)
    np.testing.assert_allclose(out["nis"].to_numpy(), nis, rtol=1e-9, atol=1e-9)
    assert np.abs(res).max() > 1e-3  # the comparison is not trivially zero


def test_ukf_state_matches_filterpy():
    model, tr, _ = _setup()
    _, _, post = _run_filterpy_ukf(model, tr)
    cfg, mats = model.kernel_config("ukf-mlp", adapt=False)
    state = model.new_state()
    from vids.pipeline.model import run_trace

    outs = run_trace(state, cfg, mats, tr)
    np.testing.assert_allclose(outs[:, K.O_X:K.O_X + 3], post, rtol=0, atol=1e-9)


def test_kf_matches_filterpy():
    model = trained_model()
    tr = drive(30.0, seed=8)
    out = model.detect(tr, method="kf-physics")
    fit = model.methods["kf-physics"]
    dyn = PhysicsDynamics(model.physics)
    kf = KalmanFilter(dim_x=3, dim_z=3)
    F, _ = dyn.matrices(0.0, 0.0, model.sample_interval)
    p = model.physics
    B = np.array([[0, 0, 0], [0, 0, 0], [p.throttle_gain, -p.brake_gain, -p.resistance_accel]], dtype=float)
    kf.F, kf.H, kf.Q, kf.R = F, np.eye(3), fit.process_noise.copy(), fit.measurement_noise.copy()
    z = tr[["speed", "yaw_rate", "accel"]].to_numpy()
    c = tr[["throttle", "brake"]].to_numpy()
    kf.x, kf.P = z[0].copy(), fit.initial_cov.copy()
    res = [np.zeros(3)]
    for k in range(1, len(z)):
        kf.predict(u=np.array([c[k - 1, 0], c[k - 1, 1], 1.0]), B=B)
        kf.update(z[k])
        res.append(np.ravel(kf.y).copy())
    np.testing.assert_allclose(out[["r_speed", "r_yaw_rate", "r_accel"]].to_numpy(), np.array(res), rtol=0, atol=1e-9)


def test_learned_transition_matches_numpy_formula():
    model = trained_model()
    dyn = LearnedDynamics(model.theta, model.hidden, model.normaliser, model.yaw, model.lead)
    from vids.model.mlp import predict

    x = np.array([12.0, 0.05, 0.4])
    value = {"pedal": float(unified_pedal(0.3, 0.0)), "throttle": 0.3, "brake": 0.0, "steer": 0.1,
             "speed": x[0], "yaw_rate": x[1], "accel": x[2]}
    feats = np.array([[value[i.source] for i in INPUTS]])  # no history: lagged inputs take these commands
    a = model.normaliser.untarget(predict(model.theta, model.hidden, model.normaliser.inputs(feats)))[0]
    nxt = dyn.transition(x, 0.3, 0.0, 0.1, 0.05)
    assert nxt[0] == pytest.approx(12.0 + 0.05 * 0.4)
    assert nxt[1] == pytest.approx(model.yaw.predict(0.05, 12.0, 0.1))
    assert nxt[2] == pytest.approx(a, abs=1e-12)


@pytest.mark.skipif(MAX_LAG > 0, reason="the Estimator protocol predicts from one sample's commands; inputs with a "
                                        "lag need the command history that only the kernel keeps")
def test_sigma_point_estimator_matches_filterpy():
    """The general sigma-point update (re-drawn points through h) also equals filterpy 2.0.0."""
    from vids.estimate import Belief, UnscentedEstimator

    model = trained_model()
    tr = drive(10.0, seed=9)
    dyn = LearnedDynamics(model.theta, model.hidden, model.normaliser, model.yaw, model.lead)
    fit = model.methods["ukf-mlp"]
    est = UnscentedEstimator(dyn, fit.process_noise, fit.measurement_noise, model.sample_interval, model.points)
    res_fp, _, post_fp = _run_filterpy_ukf(model, tr)
    z = tr[["speed", "yaw_rate", "accel"]].to_numpy()
    c = tr[["throttle", "brake", "steer"]].to_numpy()
    belief = Belief(z[0].copy(), fit.initial_cov.copy())
    for k in range(1, len(z)):
        belief, inn = est.update(est.predict(belief, *c[k - 1]), z[k])
        np.testing.assert_allclose(inn.residual, res_fp[k], rtol=0, atol=1e-9)
        np.testing.assert_allclose(belief.mean, post_fp[k], rtol=0, atol=1e-9)
