"""Metrics against constructed data with known answers: Fitts/ISO throughput, regression,
latency, decoupling, noise amplification."""

from __future__ import annotations

import numpy as np
import pytest

from tasks import (
    decoupling_matrix,
    fitts_analysis,
    latency_from_signals,
    linear_fit,
    noise_amplification,
    segment_deltas,
)


def unit(rng: np.random.Generator) -> np.ndarray:
    u = rng.standard_normal(3)
    return u / np.linalg.norm(u)


def make_trials(
    distance: float, radius: float, dx: np.ndarray, mt: np.ndarray, rng: np.random.Generator, timeout=None
) -> list[dict]:
    """Trials of one condition whose endpoints lie dx (along the axis) past the target, plus a
    random offset perpendicular to the axis (which must not matter)."""
    timeout = np.zeros(len(dx), bool) if timeout is None else timeout
    out = []
    for i, (d, t, to) in enumerate(zip(dx, mt, timeout, strict=True)):
        start = rng.uniform(-0.1, 0.1, 3) + np.array([0, 0.15, 0])
        u = unit(rng)
        target = start + distance * u
        perp = np.cross(u, unit(rng))
        perp *= rng.uniform(0, 0.5 * radius) / np.linalg.norm(perp)
        selection = target + d * u + perp
        hit = np.linalg.norm(selection - target) <= radius and not to
        out.append(
            dict(
                index=i, condition=(distance, radius), distance=distance, radius=radius, start=start, target=target,
                selection=selection, movement_time=float(t), hit=bool(hit), timeout=bool(to),
            )
        )  # fmt: skip
    return out


def with_sample_sd(z: np.ndarray, mean: float, sd: float) -> np.ndarray:
    z = np.asarray(z, float)
    return mean + sd * (z - z.mean()) / z.std(ddof=1)


def test_effective_width_distance_and_throughput_exact():
    rng = np.random.default_rng(0)
    D, r, sd, shift, mt = 0.12, 0.02, 0.012, -0.004, 0.8
    dx = with_sample_sd(rng.standard_normal(20), shift, sd)
    trials = make_trials(D, r, dx, np.full(20, mt), rng)
    res = fitts_analysis(trials)
    (c,) = res.conditions
    we = 4.133 * sd
    de = D + shift
    ide = np.log2(de / we + 1)
    assert c.we == pytest.approx(we, rel=1e-12)
    assert c.de == pytest.approx(de, rel=1e-12)
    assert c.id_effective == pytest.approx(ide, rel=1e-12)
    assert c.mt == pytest.approx(mt, rel=1e-12)
    assert c.throughput == pytest.approx(ide / mt, rel=1e-12)
    assert c.id_nominal == pytest.approx(np.log2(0.12 / 0.04 + 1), rel=1e-12) == 2.0
    assert res.throughput == pytest.approx(ide / mt, rel=1e-12)
    n_miss = sum(not t["hit"] for t in trials)
    assert 0 < n_miss < 20  # misses enter We: that is what makes it "effective"
    assert c.n_errors == n_miss and c.error_rate == pytest.approx(n_miss / 20) and res.error_rate == c.error_rate


def test_timeouts_count_as_errors_but_not_in_we_or_mt_unless_asked():
    rng = np.random.default_rng(1)
    dx = np.concatenate([with_sample_sd(rng.standard_normal(10), 0.0, 0.005), [0.3]])
    mt = np.concatenate([np.full(10, 0.6), [5.0]])
    timeout = np.arange(11) == 10
    trials = make_trials(0.24, 0.04, dx, mt, rng, timeout=timeout)
    (c,) = fitts_analysis(trials).conditions
    assert c.n_trials == 11 and c.n_used == 10 and c.n_timeouts == 1 and c.n_errors >= 1
    assert c.we == pytest.approx(4.133 * 0.005, rel=1e-12) and c.mt == pytest.approx(0.6, rel=1e-12)
    (c_all,) = fitts_analysis(trials, include_timeouts=True).conditions
    assert c_all.n_used == 11 and c_all.mt == pytest.approx((6.0 + 5.0) / 11, rel=1e-12) and c_all.we > 2 * c.we


def test_overall_throughput_is_mean_of_condition_throughputs_and_regression_exact():
    rng = np.random.default_rng(2)
    a, b = 0.21, 0.17
    trials, expected_tp = [], []
    for D in (0.06, 0.12, 0.24):
        for r in (0.01, 0.02, 0.04):
            n = 6 + int(rng.integers(0, 10))  # unequal trial counts: the mean is over conditions
            ide_target = rng.uniform(1.0, 4.0)
            sd = D / (2**ide_target - 1) / 4.133  # so that IDe = ide_target exactly (mean shift 0)
            mt = a + b * np.log2(D / (2 * r) + 1)  # MT exactly linear in nominal ID
            trials += make_trials(D, r, with_sample_sd(rng.standard_normal(n), 0.0, sd), np.full(n, mt), rng)
            expected_tp.append(ide_target / mt)
    res = fitts_analysis(trials)
    assert len(res.conditions) == 9 and res.n_trials == len(trials)
    assert res.throughput == pytest.approx(np.mean(expected_tp), rel=1e-12)
    assert res.fit_nominal.b == pytest.approx(b, rel=1e-10)
    assert res.fit_nominal.a == pytest.approx(a, rel=1e-10)
    assert res.fit_nominal.r2 == pytest.approx(1.0, abs=1e-12) and res.fit_nominal.n == 9
    assert res.fit_effective.r2 < 0.9  # MT is not linear in the (random) effective IDs here
    assert isinstance(res.to_dict()["conditions"][0]["throughput"], float)


def test_effective_regression_exact_when_mt_linear_in_ide():
    rng = np.random.default_rng(3)
    trials = []
    for k, ide in enumerate((1.5, 2.5, 3.5, 4.5)):
        D = 0.1
        sd = D / (2**ide - 1) / 4.133
        trials += make_trials(
            D, 0.01 + 0.005 * k, with_sample_sd(rng.standard_normal(8), 0, sd), np.full(8, 0.1 + 0.2 * ide), rng
        )
    fit = fitts_analysis(trials).fit_effective
    assert (fit.a, fit.b, fit.r2) == pytest.approx((0.1, 0.2, 1.0), abs=1e-10)


def test_linear_fit_noisy_and_degenerate():
    rng = np.random.default_rng(4)
    x = np.linspace(1, 5, 50)
    y = 0.3 + 0.12 * x + 0.01 * rng.standard_normal(50)
    fit = linear_fit(x, y)
    assert abs(fit.b - 0.12) < 0.005 and 0.98 < fit.r2 < 1.0
    assert np.isnan(linear_fit(np.ones(5), np.arange(5.0)).b)
    with pytest.raises(ValueError, match="at least one"):
        fitts_analysis([])


# ---------------------------------------------------------------------------------- latency
def band_limited(rng: np.random.Generator, f_max: float, n: int = 60):
    """A random sum of sinusoids below f_max (Hz): a band-limited signal exact at any time."""
    f, phase, amp = rng.uniform(0.05, f_max, n), rng.uniform(0, 2 * np.pi, n), rng.standard_normal(n)
    return lambda t: np.sin(2 * np.pi * np.outer(t, f) + phase) @ amp / np.sqrt(n)


@pytest.mark.parametrize(("dt", "f_max"), [(0.01, 3.0), (0.1, 1.5)])  # 100 Hz; the paper's 10 Hz
def test_latency_recovers_known_delay_within_5ms(dt, f_max):
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 40.0, dt)
    for delay in (0.0, 0.0137, 0.087, 0.2345, -0.05):
        s = band_limited(rng, f_max)
        x = s(t) + 0.02 * rng.standard_normal(t.size)
        y = 1.7 * s(t - delay) + 0.3 + 0.02 * rng.standard_normal(t.size)  # gain and offset do not matter
        est = latency_from_signals(t, x, y, max_lag=0.5)
        assert abs(est - delay) < 0.005, (delay, est)


def test_latency_multichannel_and_input_checks():
    rng = np.random.default_rng(6)
    t = np.arange(0.0, 20.0, 0.02)
    delay = 0.1234
    x = np.stack([band_limited(rng, 2.0)(t) for _ in range(3)], axis=1)
    shifted = np.stack([np.interp(t - delay, t, x[:, j]) for j in range(3)], axis=1)
    assert abs(latency_from_signals(t, x, shifted) - delay) < 0.005
    with pytest.raises(ValueError, match="uniformly"):
        latency_from_signals(np.r_[t[:-1], t[-1] + 0.5], x[:, 0], x[:, 0])
    with pytest.raises(ValueError, match="shape"):
        latency_from_signals(t, x[:, 0], x[:-1, 0])


# ---------------------------------------------------------------------------------- decoupling, noise
def test_decoupling_matrix_recovers_known_coupling():
    rng = np.random.default_rng(7)
    # inputs: palm x, palm z, index height, thumb abduction; outputs: cursor x, y, z
    coupling = np.array(
        [
            [2.0, 0.0, 0.0, 0.0],
            [0.0, 0.05, 3.0, -0.4],  # height; thumb couples into it (the paper's frame-150 effect)
            [0.0, 2.0, 0.0, 0.0],
        ]
    )
    deltas_in = rng.standard_normal((40, 4)) * [0.05, 0.05, 0.02, 0.3]
    exact = decoupling_matrix(deltas_in, deltas_in @ coupling.T)
    assert exact.shape == (3, 4)
    np.testing.assert_allclose(exact, coupling, atol=1e-10)
    noisy = decoupling_matrix(deltas_in, deltas_in @ coupling.T + 1e-4 * rng.standard_normal((40, 3)))
    np.testing.assert_allclose(noisy, coupling, atol=0.02)
    with pytest.raises(ValueError, match="rank"):
        decoupling_matrix(deltas_in[:, [0, 0, 1]], deltas_in[:, :2])


def test_segment_deltas_feed_decoupling():
    rng = np.random.default_rng(8)
    hand = np.cumsum(rng.standard_normal((200, 2)) * 0.01, axis=0)
    cursor = hand @ np.array([[1.5, 0.1], [0.0, 2.0]]).T + 0.02
    segments = [(i, i + 10) for i in range(0, 190, 10)]
    np.testing.assert_array_equal(segment_deltas(hand, segments)[0], hand[10] - hand[0])
    m = decoupling_matrix(segment_deltas(hand, segments), segment_deltas(cursor, segments))
    np.testing.assert_allclose(m, [[1.5, 0.1], [0.0, 2.0]], atol=1e-10)


def test_noise_amplification_recovers_known_gain():
    rng = np.random.default_rng(9)
    still = np.array([0.01, 0.2, -0.5]) + rng.standard_normal((500, 3)) * [0.001, 0.002, 0.01]
    gains = np.array([2.5, 0.4, -3.0])
    out = still * gains + np.array([0.1, 0.0, 0.05])
    np.testing.assert_allclose(noise_amplification(still, out), np.abs(gains), rtol=1e-12)
    assert noise_amplification(still[:, 0], 4.0 * still[:, 0]) == pytest.approx(4.0, rel=1e-12)
    smoothed = np.convolve(still[:, 2], np.ones(5) / 5, mode="valid")  # a 5-tap mean: white noise / sqrt(5)
    assert noise_amplification(still[2:-2, 2], smoothed) == pytest.approx(1 / np.sqrt(5), rel=0.15)
