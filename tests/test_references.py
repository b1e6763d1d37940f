"""References (docs/method.md §3): step, sine, square."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flexjoint import ControllerSpec, Reference, SimConfig, paper_preset, simulate
from flexjoint.errors import ConfigError, ParameterError

SETTINGS = settings(max_examples=100, deadline=None)


def test_step_is_one_before_10s_and_zero_after():
    r = Reference("step")
    t = np.array([0.0, 0.05, 5.0, 9.95, 9.999999, 10.0, 10.05, 15.0])
    x, v = r.evaluate(t)
    np.testing.assert_array_equal(x, [1, 1, 1, 1, 1, 0, 0, 0])
    np.testing.assert_array_equal(v, 0.0)
    assert r.evaluate(np.nextafter(10.0, 0.0))[0] == 1.0


def test_step_amplitude_and_switch_time():
    x, _ = Reference("step", amplitude=-0.5, switch_time=2.0).evaluate([0.0, 1.99, 2.0, 3.0])
    np.testing.assert_array_equal(x, [-0.5, -0.5, 0.0, 0.0])


@SETTINGS
@given(t=st.floats(0.0, 100.0))
def test_sine_is_sin_t_with_cos_derivative(t):
    x, v = Reference("sine").evaluate(t)
    assert float(x) == pytest.approx(math.sin(t), abs=1e-15)
    assert float(v) == pytest.approx(math.cos(t), abs=1e-15)


@SETTINGS
@given(t=st.floats(0.0, 50.0), amp=st.floats(-3, 3), omega=st.floats(0.1, 5), phase=st.floats(-4, 4))
def test_sine_derivative_is_derivative(t, amp, omega, phase):
    r = Reference("sine", amplitude=amp, omega=omega, phase=phase)
    h = 1e-5
    xp, _ = r.evaluate(t + h)
    xm, _ = r.evaluate(t - h)
    _, v = r.evaluate(t)
    assert float(v) == pytest.approx((float(xp) - float(xm)) / (2 * h), abs=1e-6 * (1 + abs(amp) * omega**3))
    x, _ = r.evaluate(t)
    assert float(x) == pytest.approx(amp * math.sin(omega * t + phase), abs=1e-12)


@SETTINGS
@given(period=st.floats(0.2, 20.0), amp=st.floats(-3, 3).filter(lambda a: abs(a) > 1e-3),
       low=st.floats(-3, 3), frac=st.floats(0.001, 0.999), k=st.integers(0, 20))
def test_square_period_and_amplitude(period, amp, low, frac, k):
    r = Reference("square", amplitude=amp, period=period, low=low)
    t = (k + frac) * period
    x, v = r.evaluate(t)
    if abs(frac - 0.5) > 1e-6:  # away from the edge: first half at A, second at low
        assert float(x) == (amp if frac < 0.5 else low)
    assert float(v) == 0.0


def test_square_default_shape():
    r = Reference("square")  # period 4 s, amplitude 1, low 0
    t = np.arange(0.0, 12.0, 0.05)
    x, v = r.evaluate(t)
    assert set(np.unique(x)) == {0.0, 1.0}
    np.testing.assert_array_equal(v, 0.0)
    # rising edges at 0, 4, 8 s, falling edges at 2, 6, 10 s
    rises = t[1:][np.diff(x) > 0]
    falls = t[1:][np.diff(x) < 0]
    np.testing.assert_allclose(rises, [4.0, 8.0], atol=1e-9)
    np.testing.assert_allclose(falls, [2.0, 6.0, 10.0], atol=1e-9)
    assert x.mean() == pytest.approx(0.5, abs=0.01)


def test_evaluate_keeps_shape():
    x, v = Reference("sine").evaluate(np.zeros((2, 3)))
    assert x.shape == (2, 3) and v.shape == (2, 3)


@pytest.mark.parametrize("kind", ["ramp", "Step", "", "square-wave"])
def test_unknown_kind_is_config_error(kind):
    with pytest.raises(ConfigError, match="reference"):
        Reference(kind)
    with pytest.raises(ConfigError):
        Reference.from_name(kind)


def test_bad_parameters():
    with pytest.raises(ParameterError, match="period"):
        Reference("square", period=0.0)
    with pytest.raises(ParameterError, match="amplitude"):
        Reference("step", amplitude=math.nan)
    with pytest.raises(ConfigError, match="freq"):
        Reference.from_mapping({"kind": "sine", "freq": 2.0})
    assert Reference.from_mapping({"kind": "sine", "omega": 2.0}).omega == 2.0
    r = Reference("sine")
    assert Reference.from_name(r) is r


@pytest.mark.parametrize("ref", [Reference("step"), Reference("sine"),
                                 Reference("square", period=3.0, amplitude=0.7, low=-0.2),
                                 Reference("step", switch_time=4.0)])
def test_kernel_uses_reference_at_control_instants(ref):
    spec = paper_preset("pd-pd")
    traj = simulate(spec, reference=ref)
    x, v = ref.evaluate(traj.t_control)
    np.testing.assert_allclose(traj.signals["x1d"], x, rtol=0, atol=1e-15)
    np.testing.assert_allclose(traj.signals["x1d_dot"], v, rtol=0, atol=1e-15)
    np.testing.assert_allclose(traj.t_control, np.arange(200) * 0.05, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(traj.signals["e1"], traj.signals["x1d"] - traj.states[::10, 0][:200])


def test_step_over_a_longer_episode_returns_to_zero():
    traj = simulate(ControllerSpec("pd-pd", kp1=52.19, kd1=10.18, kp2=144.5, kd2=8.636),
                    config=SimConfig(duration=20.0))
    x1d = traj.signals["x1d"]
    assert np.all(x1d[:200] == 1.0) and np.all(x1d[200:] == 0.0)
    assert abs(traj.states[-1, 0]) < 0.02  # the link follows it back
