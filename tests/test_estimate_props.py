"""Estimator properties: UKF == KF on linear models, SPD covariances, guarded Cholesky, NIS consistency."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from _plant import drive, trained_model
from vids.estimate import Belief, KalmanEstimator, MerwePoints, UnscentedEstimator
from vids.estimate.linalg import condition_covariance
from vids.estimate.sigma import guarded_cholesky
from vids.model.physics import PhysicsModel
from vids.model.transition import PhysicsDynamics


def _spd(rng, n=3, scale=1.0):
    a = rng.normal(size=(n, n)) * scale
    return a @ a.T + 1e-3 * np.eye(n)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([0.3, 1.0]))
def test_ukf_equals_kf_on_linear_model(seed, alpha):
    """For a linear transition and identity measurement the unscented moments are exact."""
    rng = np.random.default_rng(seed)
    dyn = PhysicsDynamics(PhysicsModel(2.5, 6.0, 0.2))
    Q, R = _spd(rng, scale=0.1), _spd(rng, scale=0.1)
    kf = KalmanEstimator(dyn, Q, R, dt=0.05)
    ukf = UnscentedEstimator(dyn, Q, R, dt=0.05, points=MerwePoints(3, alpha=alpha))
    b_kf = b_ukf = Belief(rng.normal(size=3) + [10, 0, 0], _spd(rng))
    for _ in range(5):
        u = rng.uniform(0, 1, 3)
        b_kf, b_ukf = kf.predict(b_kf, *u), ukf.predict(b_ukf, *u)
        np.testing.assert_allclose(b_ukf.mean, b_kf.mean, atol=1e-10)
        np.testing.assert_allclose(b_ukf.cov, b_kf.cov, atol=1e-10)
        z = b_kf.mean + rng.normal(size=3) * 0.1
        (b_kf, i_kf), (b_ukf, i_ukf) = kf.update(b_kf, z), ukf.update(b_ukf, z)
        np.testing.assert_allclose(i_ukf.residual, i_kf.residual, atol=1e-10)
        np.testing.assert_allclose(i_ukf.cov, i_kf.cov, atol=1e-10)
        assert i_ukf.nis == pytest.approx(i_kf.nis, rel=1e-8, abs=1e-10)
        np.testing.assert_allclose(b_ukf.cov, b_kf.cov, atol=1e-9)


def test_update_leaves_out_missing_components():
    dyn = PhysicsDynamics(PhysicsModel(2.5, 6.0, 0.2))
    kf = KalmanEstimator(dyn, 1e-3 * np.eye(3), 1e-2 * np.eye(3), dt=0.05)
    b = Belief(np.array([10.0, 0.0, 0.5]), 0.1 * np.eye(3))
    post, inn = kf.update(b, np.array([10.5, np.nan, np.nan]))
    assert np.isnan(inn.residual[1:]).all() and inn.residual[0] == pytest.approx(0.5)
    assert post.mean[1:] == pytest.approx(b.mean[1:])  # uncorrelated components untouched
    assert inn.nis == pytest.approx(0.25 / 0.11)


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_guarded_cholesky(seed):
    rng = np.random.default_rng(seed)
    A = _spd(rng)
    L, B = np.empty((3, 3)), np.empty((3, 3))
    assert guarded_cholesky(A, L, B) == 0
    np.testing.assert_allclose(L @ L.T, A, rtol=1e-12, atol=1e-12)
    bad = A - (np.linalg.eigvalsh(A).max() * 2) * np.outer([1, 0, 0], [1, 0, 0])  # indefinite
    assert guarded_cholesky(bad, L, B) > 0
    assert np.isfinite(L).all() and np.all(np.diag(L) > 0)


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(1e-8, 1e8))
def test_condition_covariance_keeps_spd(seed, scale):
    rng = np.random.default_rng(seed)
    P = _spd(rng, scale=np.sqrt(scale))
    P[0, 1] += 1e-9  # slightly asymmetric
    condition_covariance(P, 1e-6, 1e4, np.empty(3))
    assert np.array_equal(P, P.T)
    d = np.diag(P)
    assert np.all(d >= 1e-6 * (1 - 1e-12)) and np.all(d <= 1e4 * (1 + 1e-12))
    assert np.linalg.eigvalsh(P).min() > -1e-9 * d.max()


@pytest.mark.parametrize("method", ["ukf-mlp", "kf-physics"])
def test_nis_is_consistent_on_attack_free_data(method):
    """Mean NIS is about the measurement dimension (3) on attack-free data."""
    v = trained_model().detect(drive(200.0, seed=50), method=method)
    assert 2.0 < np.nanmean(v["nis"]) < 5.0


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([(1, 1, 1), (1, 0, 1), (0, 1, 1), (1, 1, 0), (0, 0, 1)]),
       st.floats(-12, 2))
def test_the_adjugate_update_equals_the_cholesky_one(seed, present, log_r):
    """The monitor's 3 x 3 update (the inverse written out) against the guarded-Cholesky closed form: the same
    state, covariance, innovation, its covariance and NIS to rounding (1e-9 relative, 1e-11 of the prior's
    scale: the posterior covariance is a difference of nearly equal terms in both forms), absent readings
    included; a near-singular S takes the Cholesky path itself."""
    from vids.estimate.ukf import N_MATS, N_VEC, adjugate_update, identity_update

    rng = np.random.default_rng(seed)
    mask = np.array(present, dtype=float)
    for P0 in (_spd(rng, scale=rng.uniform(0.01, 3)), np.ones((3, 3)) + 1e-15 * np.eye(3)):
        R = np.diag(10.0 ** (log_r + rng.uniform(-1, 1, 3)))
        if P0[0, 1] == 1.0:  # rank one plus a vanishing R: det S is ~0, the fallback runs
            R = np.diag([1e-300, 1e-300, 1e-300])
        x0 = rng.normal(size=3)
        z = x0 + rng.normal(size=3)
        outs = []
        for update in ("adjugate", "cholesky"):
            x, P, y, S = x0.copy(), P0.copy(), np.empty(3), np.empty((3, 3))
            M, v = np.zeros((N_MATS, 3, 3)), np.zeros(N_VEC)
            if update == "adjugate":
                nis = adjugate_update(x, P, z, mask, R, y, S, M, v)
            else:
                nis = identity_update(x, P, z, mask, R, y, S, M, v, False)
            outs.append((x, P, y, S, np.array([nis])))
        for a, b in zip(*outs):
            scale = max(1.0, float(np.abs(P0).max()), float(np.nanmax(np.abs(b))))
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-11 * scale, equal_nan=True)
