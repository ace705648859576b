"""Built-in filters (savgol, butterworth) on a realistic knee-angle curve, gaps, containers, errors."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from hipkin_core.containers import JointAngles, Keypoints2D, Keypoints3D, uniform_times
from hipkin_core.errors import ValidationError
from hipkin_core.gaps import finite_runs
from hipkin_plugins.filters import register_stages
from hipkin_plugins.filters.butterworth import ButterworthFilter
from hipkin_plugins.filters.savgol import SavitzkyGolayFilter, savgol_cutoff_hz

STRIDE_S = 1.1
STRIDES = 8
SWING_PEAK_DEG = 60.0


def _bump(phase: np.ndarray, centre: float, width: float) -> np.ndarray:
    """Periodic Gaussian bump over the gait cycle (phase in [0, 1))."""
    d = (phase - centre + 0.5) % 1.0 - 0.5
    return np.exp(-0.5 * (d / width) ** 2)


def knee_angle(t: np.ndarray) -> np.ndarray:
    """Analytic knee flexion (deg) over a 1.1 s stride: ~6 at contact, 18 loading peak at 15 %,
    ~2 in mid-stance, 60 swing peak at 72 %."""
    phase = (np.asarray(t) / STRIDE_S) % 1.0
    return 2.0 + 3.0 * _bump(phase, 0.0, 0.03) + 16.0 * _bump(phase, 0.15, 0.06) + 58.0 * _bump(phase, 0.72, 0.085)


def gait(rate: float, noise_deg: float = 0.5, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times, clean and noisy knee angle of STRIDES strides sampled at ``rate`` (offset from the peaks)."""
    times = uniform_times(int(STRIDES * STRIDE_S * rate), rate, start=0.013)
    clean = knee_angle(times)
    noisy = clean + np.random.default_rng(seed).normal(0.0, noise_deg, times.size)
    return times, clean, noisy


def swing_peaks(times: np.ndarray, signal: np.ndarray) -> np.ndarray:
    """Maximum of each full interior stride (strides 1 .. STRIDES-2)."""
    return np.array(
        [signal[(times >= s * STRIDE_S) & (times < (s + 1) * STRIDE_S)].max() for s in range(1, STRIDES - 1)]
    )


def test_curve_is_a_plausible_knee_cycle() -> None:
    fine = np.linspace(0, STRIDE_S, 11001)
    k = knee_angle(fine)
    phase = fine / STRIDE_S
    assert k.max() == pytest.approx(SWING_PEAK_DEG, abs=0.01)
    assert phase[k.argmax()] == pytest.approx(0.72, abs=0.001)
    assert k[(phase > 0.1) & (phase < 0.2)].max() == pytest.approx(18.0, abs=0.1)
    assert 0.0 <= k[(phase > 0.3) & (phase < 0.5)].min() <= 5.0
    assert 4.0 <= k[0] <= 7.0


# ------------------------------------------------------------------------------------------ savgol


@pytest.mark.parametrize("rate", [30.0, 100.0])
def test_default_savgol_keeps_the_swing_peak_and_does_not_warn(rate: float) -> None:
    times, clean, noisy = gait(rate)
    f = SavitzkyGolayFilter()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = f.filter_array(noisy[:, None], times)[:, 0]
        exact = f.filter_array(clean[:, None], times)[:, 0]
    assert np.abs(swing_peaks(times, out) - swing_peaks(times, clean)).max() < 2.0
    assert np.abs(swing_peaks(times, exact) - swing_peaks(times, clean)).max() < 0.1
    assert np.abs(swing_peaks(times, out) - SWING_PEAK_DEG).max() < 2.0
    assert np.std(out - clean) < 0.8 * np.std(noisy - clean)


@pytest.mark.parametrize("rate, window", [(30.0, 7), (50.0, 11), (60.0, 13), (100.0, 21)])
def test_default_window_and_cutoff_at_common_rates(rate: float, window: int) -> None:
    f = SavitzkyGolayFilter()
    assert f.window_samples(rate) == window
    assert 6.0 <= f.cutoff_hz(rate) < 9.0
    times = uniform_times(50, rate)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        f.filter_array(np.zeros((50, 1)), times)


@pytest.mark.parametrize(
    ("rate", "window"), [(24.0, 7), (25.0, 7), (30.0, 9), (50.0, 13), (60.0, 17), (100.0, 27), (120.0, 33)]
)
def test_a_window_by_cutoff_is_the_longest_that_keeps_it_at_any_rate(rate: float, window: int) -> None:
    f = SavitzkyGolayFilter(target_cutoff_hz=6.0)
    assert f.window_samples(rate) == window and f.window_s is None
    assert 6.0 <= f.cutoff_hz(rate) and savgol_cutoff_hz(window + 2, 4, rate) < 6.0
    times, clean, noisy = gait(rate)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # never the flattening warning: the cutoff is kept
        out = f.filter_array(noisy[:, None], times)[:, 0]
    assert np.abs(swing_peaks(times, out) - swing_peaks(times, clean)).max() < 3.0
    assert np.std(out - clean) < 0.85 * np.std(noisy - clean)  # 7 samples at 24-25 Hz: the least smoothing
    assert SavitzkyGolayFilter(**f.get_params()).window_samples(rate) == window


@pytest.mark.parametrize(
    ("target", "rate", "polyorder", "window"), [(14.9, 30.0, 2, 5), (6.0, 20.0, 4, 7), (10.0, 30.0, 4, 7)]
)
def test_a_cutoff_no_window_keeps_gives_the_shortest_that_smooths_and_says_so(target, rate, polyorder, window) -> None:
    f = SavitzkyGolayFilter(target_cutoff_hz=target, polyorder=polyorder)
    with pytest.warns(UserWarning, match=rf"no window keeps target_cutoff_hz={target:g} Hz .* {window} samples, keeps"):
        assert f.window_samples(rate) == window
    times, clean, noisy = gait(rate)
    with pytest.warns(UserWarning, match="no window keeps") as caught:
        out = f.filter_array(noisy[:, None], times)[:, 0]
    assert len(caught) == 1  # not the flattening warning as well
    assert not np.allclose(out, noisy)  # it smooths: polyorder + 1 samples would pass the data through


def test_windows_stay_where_the_coefficients_are_sound() -> None:
    times = uniform_times(6000, 1000.0)
    signal = 10.0 + np.sin(2 * np.pi * 0.2 * times)
    low = SavitzkyGolayFilter(target_cutoff_hz=0.5, min_cutoff_hz=0.0)
    assert low.window_samples(1000.0) <= 2001
    out = low.filter_array(signal[:, None], times)[:, 0]
    assert np.abs(out - signal).max() < 0.05  # a 0.2 Hz wave kept, not zeroed
    with pytest.raises(ValidationError, match=r"window=3001 samples; expected at most 2001"):
        SavitzkyGolayFilter(window=3001)
    with pytest.raises(ValidationError, match=r"window_s=5 s is 5000 samples at 1000 Hz; expected at most 2001"):
        SavitzkyGolayFilter(window_s=5.0).window_samples(1000.0)


def test_a_clone_with_another_window_parameter_is_taken_like_a_fresh_one() -> None:
    import copy

    params = copy.deepcopy(SavitzkyGolayFilter().get_params())
    assert SavitzkyGolayFilter(**{**params, "window": 9}).window_samples(30.0) == 9
    assert SavitzkyGolayFilter(**{**params, "target_cutoff_hz": 6.0}).window_samples(60.0) == 17
    with pytest.raises(ValidationError, match="give one of"):
        SavitzkyGolayFilter(**{**SavitzkyGolayFilter(window_s=0.3).get_params(), "window": 9})


@pytest.mark.parametrize(
    "params",
    [{"window_s": 0.3, "target_cutoff_hz": 6.0}, {"window": 9, "target_cutoff_hz": 6.0}, {"window_s": None}],
)
def test_one_of_window_s_window_and_cutoff_hz(params: dict) -> None:
    with pytest.raises(
        ValidationError, match=r"give one of window_s \(seconds\), window \(samples\) or target_cutoff_hz"
    ):
        SavitzkyGolayFilter(**params)


def test_paper_preset_warns_and_flattens_the_peak_at_30fps() -> None:
    times, clean, noisy = gait(30.0)
    f = SavitzkyGolayFilter.paper()
    assert f.get_params() == {
        "window_s": 1.0,
        "window": None,
        "polyorder": 4,
        "min_cutoff_hz": 6.0,
        "target_cutoff_hz": None,
    }
    assert f.window_samples(30.0) == 31 and f.window_samples(50.0) == 51
    assert f.cutoff_hz(30.0) < 2.0
    with pytest.warns(UserWarning, match=r"31 samples .*30 Hz.*-3 dB cutoff of 1\.6\d Hz.*flatten"):
        out = f.filter_array(noisy[:, None], times)[:, 0]
    loss = swing_peaks(times, clean) - swing_peaks(times, out)
    assert loss.min() > 2.0  # far more, in fact (~18 deg)


def test_cutoff_matches_the_frequency_response() -> None:
    f = SavitzkyGolayFilter()
    rate = 50.0
    fc = f.cutoff_hz(rate)
    t = uniform_times(2000, rate)
    tone = np.sin(2 * np.pi * fc * t)[:, None]
    out = f.filter_array(tone, t)[500:-500, 0]
    assert np.abs(out).max() == pytest.approx(1 / np.sqrt(2), abs=0.01)


def test_even_window_is_rounded_up_with_a_warning() -> None:
    with pytest.warns(UserWarning, match="window=6 is even; using 7"):
        even = SavitzkyGolayFilter(window=6)
    odd = SavitzkyGolayFilter(window=7)
    assert even.window_samples(30.0) == 7
    times, _, noisy = gait(30.0)
    np.testing.assert_array_equal(even.filter_array(noisy[:, None], times), odd.filter_array(noisy[:, None], times))
    # an even window derived from window_s is rounded silently: 0.2 s at 50 Hz = 10 -> 11
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert SavitzkyGolayFilter(window_s=0.2).window_samples(50.0) == 11


def test_input_shorter_than_the_window() -> None:
    f = SavitzkyGolayFilter(window=21, polyorder=2, min_cutoff_hz=0.0)
    rate = 100.0
    t = uniform_times(12, rate)
    x = (np.sin(2 * np.pi * 3 * t) + 0.05 * np.random.default_rng(3).normal(size=t.size))[:, None]
    out = f.filter_array(x, t)
    assert np.isfinite(out).all() and not np.allclose(out, x)
    # a quadratic is fitted exactly by the reduced (11-sample) window
    quad = (1 + 2 * t - 30 * t**2)[:, None]
    np.testing.assert_allclose(f.filter_array(quad, t), quad, atol=1e-9)
    # runs of polyorder + 1 samples or fewer come back unfiltered
    tiny = np.array([[0.0], [5.0], [1.0]])
    np.testing.assert_array_equal(f.filter_array(tiny, uniform_times(3, rate)), tiny)


def test_too_short_window_is_clamped_above_polyorder() -> None:
    assert SavitzkyGolayFilter(window_s=0.05, polyorder=4).window_samples(30.0) == 5
    assert SavitzkyGolayFilter(window_s=0.05, polyorder=3).window_samples(30.0) == 5


# ------------------------------------------------------------------------------------- both filters

FILTERS = [SavitzkyGolayFilter(), ButterworthFilter()]


@pytest.mark.parametrize("f", FILTERS, ids=repr)
def test_nan_gaps_are_preserved_and_both_sides_filtered(f) -> None:
    times, clean, noisy = gait(60.0, noise_deg=2.0)
    values = np.stack([noisy, noisy[::-1]], axis=1)
    values[200:230, 0] = np.nan
    values[100, 1] = np.nan
    before = values.copy()
    out = f.filter_array(values, times)
    np.testing.assert_array_equal(values, before)  # input untouched
    np.testing.assert_array_equal(np.isnan(out), np.isnan(values))
    for side in (slice(150, 200), slice(230, 280)):
        assert not np.allclose(out[side, 0], values[side, 0])
        assert np.std(out[side, 0] - clean[side]) < np.std(values[side, 0] - clean[side])
    # each side is filtered on its own: it equals filtering that run alone
    alone = f.filter_array(values[230:, :1], times[230:])
    np.testing.assert_allclose(out[230:, :1], alone, atol=1e-12)


@pytest.mark.parametrize("f", FILTERS, ids=repr)
def test_constant_passes_deterministic_and_same_shape(f) -> None:
    times = uniform_times(200, 50.0)
    values = np.full((200, 3), -7.25)
    out = f.filter_array(values, times)
    np.testing.assert_allclose(out, values, atol=1e-9)
    noisy = np.random.default_rng(4).normal(size=(200, 3))
    np.testing.assert_array_equal(f.filter_array(noisy, times), f.filter_array(noisy, times))
    assert f.filter_array(np.zeros((1, 2)), np.zeros(1)).shape == (1, 2)
    assert f.filter_array(np.zeros((0, 2)), np.zeros(0)).shape == (0, 2)


@pytest.mark.parametrize("f", FILTERS, ids=repr)
def test_containers_keypoints2d_scores_unchanged(f) -> None:
    rng = np.random.default_rng(5)
    frames = 90
    values = np.empty((frames, 17, 3))
    values[..., :2] = 300 + np.cumsum(rng.normal(0, 2.0, (frames, 17, 2)), axis=0)
    values[..., 2] = rng.uniform(0.2, 1.0, (frames, 17))
    values[40:45, 13, :2] = np.nan
    values[40:45, 13, 2] = 0.0
    kp = Keypoints2D(values, "coco17", fps=30.0, image_size=(640, 480))
    out = f.apply(kp)
    assert isinstance(out, Keypoints2D)
    np.testing.assert_array_equal(out.scores, kp.scores)
    np.testing.assert_array_equal(np.isnan(out.xy), np.isnan(kp.xy))
    assert not np.allclose(out.xy[:40], kp.xy[:40])

    angles = JointAngles(np.cumsum(rng.normal(size=(90, 4)), axis=0), uniform_times(90, 30.0))
    smoothed = f.apply(angles)
    assert isinstance(smoothed, JointAngles) and smoothed.columns == angles.columns

    kp3 = Keypoints3D(rng.normal(size=(90, 17, 3)), "h36m17", fps=30.0)
    assert f.apply(kp3).positions.shape == kp3.positions.shape


@pytest.mark.parametrize("f", FILTERS, ids=repr)
def test_non_uniform_times_are_rejected(f) -> None:
    times = uniform_times(100, 50.0)
    times[50:] += 0.01  # one step of 30 ms among 20 ms steps
    with pytest.raises(ValidationError, match=r"times: .*uniformly sampled.*resample"):
        f.filter_array(np.zeros((100, 1)), times)


@pytest.mark.parametrize("f", FILTERS, ids=repr)
def test_repr_and_get_params_round_trip(f) -> None:
    clone = type(f)(**f.get_params())
    assert clone.get_params() == f.get_params()
    assert repr(f).startswith(type(f).__name__ + "(")


# -------------------------------------------------------------------------------------- butterworth


def test_butterworth_is_zero_phase_and_keeps_the_peak_timing() -> None:
    times, clean, noisy = gait(100.0)
    out = ButterworthFilter(cutoff_hz=6.0).filter_array(noisy[:, None], times)[:, 0]
    for s in range(1, STRIDES - 1):
        stride = (times >= s * STRIDE_S) & (times < (s + 1) * STRIDE_S)
        assert abs(int(np.argmax(out[stride])) - int(np.argmax(clean[stride]))) <= 1
    assert np.abs(swing_peaks(times, out) - swing_peaks(times, clean)).max() < 2.0


def test_butterworth_attenuation() -> None:
    rate = 100.0
    t = uniform_times(3000, rate)
    f = ButterworthFilter(cutoff_hz=6.0, order=2)

    def gain(freq: float) -> float:
        out = f.filter_array(np.sin(2 * np.pi * freq * t)[:, None], t)[500:-500, 0]
        return float(np.abs(out).max())

    assert gain(1.0) == pytest.approx(1.0, abs=0.01)
    assert gain(6.0) == pytest.approx(0.5, abs=0.01)  # -3 dB design, squared by filtfilt: -6 dB
    assert gain(25.0) < 0.01


def test_butterworth_short_runs() -> None:
    f = ButterworthFilter(cutoff_hz=5.0, order=2)
    t = uniform_times(8, 50.0)
    x = np.random.default_rng(6).normal(size=(8, 1))
    out = f.filter_array(x, t)  # 8 samples: shorter than the default pad, padded with 7
    assert np.isfinite(out).all() and not np.allclose(out, x)
    short = x[:6]  # fewer than 3 * order + 1 = 7 samples: unfiltered
    np.testing.assert_array_equal(f.filter_array(short, t[:6]), short)


def test_butterworth_cutoff_above_nyquist_names_both() -> None:
    with pytest.raises(ValidationError, match=r"cutoff_hz=20 Hz.*Nyquist frequency 15 Hz"):
        ButterworthFilter(cutoff_hz=20.0).filter_array(np.zeros((50, 1)), uniform_times(50, 30.0))


# ------------------------------------------------------------------------------------ invalid params


@pytest.mark.parametrize(
    "factory, kwargs, message",
    [
        (SavitzkyGolayFilter, {"window_s": 0.2, "window": 11}, "give one of window_s"),
        (SavitzkyGolayFilter, {"window_s": None}, "found none of them"),
        (SavitzkyGolayFilter, {"window_s": -0.1}, "window_s must be finite and > 0"),
        (SavitzkyGolayFilter, {"window": 5, "polyorder": 5}, "window=5 samples must exceed polyorder=5"),
        (SavitzkyGolayFilter, {"window": 11.0}, "window must be an integer"),
        (SavitzkyGolayFilter, {"polyorder": -1}, "polyorder must be >= 0"),
        (SavitzkyGolayFilter, {"min_cutoff_hz": float("nan")}, "min_cutoff_hz"),
        (ButterworthFilter, {"cutoff_hz": 0.0}, "cutoff_hz must be finite and > 0"),
        (ButterworthFilter, {"order": 0}, "order must be >= 1"),
        (ButterworthFilter, {"order": True}, "order must be an integer"),
    ],
)
def test_invalid_params_are_rejected(factory, kwargs: dict, message: str) -> None:
    with pytest.raises(ValidationError, match=message):
        factory(**kwargs)


def test_window_alone_overrides_the_default_window_s() -> None:
    f = SavitzkyGolayFilter(window=9)
    assert f.window_s is None and f.window == 9 and f.window_samples(100.0) == 9


def test_bad_shapes_are_rejected() -> None:
    f = SavitzkyGolayFilter()
    with pytest.raises(ValidationError, match=r"values: expected a \(T, D\)"):
        f.filter_array(np.zeros(10), uniform_times(10, 30.0))
    with pytest.raises(ValidationError, match=r"times: expected shape \(10,\)"):
        f.filter_array(np.zeros((10, 1)), uniform_times(9, 30.0))


# --------------------------------------------------------------------------------------- plumbing


def test_finite_runs() -> None:
    assert finite_runs(np.array([True, True, False, True, False, False, True])) == [(0, 2), (3, 4), (6, 7)]
    assert finite_runs(np.array([], dtype=bool)) == []


def test_registration_is_lazy_strings() -> None:
    calls = []
    register_stages(lambda *args, **kwargs: calls.append(args))
    assert ("filter", "savgol", "hipkin_plugins.filters.savgol:SavitzkyGolayFilter") in calls
    assert ("filter", "butterworth", "hipkin_plugins.filters.butterworth:ButterworthFilter") in calls


def test_core_gap_helpers_serve_a_third_party_filter() -> None:
    """The gap plumbing lives in the core (hipkin_core.gaps): a filter outside the built-ins uses it as is."""
    from hipkin_core.gaps import apply_by_runs
    from hipkin_core.stages import Filter
    from hipkin_core.testing import check_plugin

    class MovingMean(Filter):
        def filter_array(self, values: np.ndarray, times: np.ndarray) -> np.ndarray:
            def make(rate: float):
                kernel = np.ones(3) / 3.0
                return lambda block: np.stack(
                    [np.convolve(np.pad(col, 1, mode="edge"), kernel, mode="valid") for col in block.T], axis=1
                )

            return apply_by_runs(values, times, "MovingMean", make)

    check_plugin(MovingMean())
    values = np.array([[1.0], [np.nan], [3.0], [6.0], [9.0]])
    out = MovingMean().filter_array(values, uniform_times(5, 10.0))
    assert np.isnan(out[1, 0]) and out[0, 0] == 1.0 and out[3, 0] == pytest.approx(6.0)
