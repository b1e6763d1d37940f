"""Metrics: cost, IAE/ISE/ITAE, step overshoot and settling, final error, peak torque."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from flexjoint import Reference, SimConfig, paper_preset, simulate
from flexjoint.metrics import Metrics, compute_metrics, step_metrics


def test_step_metrics_on_a_synthetic_response():
    t = np.arange(7.0)
    x = np.array([0.0, 0.5, 1.2, 0.9, 1.01, 1.0, 1.0])
    overshoot, settling = step_metrics(t, x, target=1.0, initial=0.0)
    assert overshoot == pytest.approx(20.0)
    assert settling == 4.0  # last sample outside the 2 % band is t = 3


def test_step_metrics_negative_step_and_offset_start():
    t = np.arange(5.0) * 0.5
    x = np.array([1.0, -0.5, -2.5, -1.9, -2.0])  # step from 1 to -2 (size 3)
    overshoot, settling = step_metrics(t, x, target=-2.0, initial=1.0)
    assert overshoot == pytest.approx(0.5 / 3 * 100)
    assert settling == 2.0  # |x + 2| = 0.1 > 0.06 at t = 1.5


def test_step_metrics_edge_cases():
    t = np.arange(4.0)
    assert step_metrics(t, np.array([0.0, 0.5, 0.9, 0.9]), 1.0, 0.0) == (0.0, None)  # never settles
    assert step_metrics(t, np.ones(4), 1.0, 0.0) == (0.0, 0.0)  # inside from the start
    assert step_metrics(t, np.ones(4), 1.0, 1.0) == (None, None)  # zero-size step
    assert step_metrics(t, np.array([0.0, np.nan, 1, 1]), 1.0, 0.0) == (None, None)
    ov, st = step_metrics(t, np.array([0.0, 0.9, 0.985, 1.0]), 1.0, 0.0, band=0.05)
    assert (ov, st) == (0.0, 2.0)


def test_step_metrics_second_order_analytic():
    zeta, wn = 0.4, 3.0
    wd = wn * math.sqrt(1 - zeta**2)
    t = np.linspace(0.0, 12.0, 1_200_001)
    x = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))
    overshoot, settling = step_metrics(t, x, 1.0, 0.0)
    assert overshoot == pytest.approx(100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)), rel=1e-6)
    # 2 % settling: last time the envelope-bounded error leaves the band, found independently
    err = np.abs(x - 1.0)
    last_out = t[np.flatnonzero(err > 0.02)[-1]]
    assert settling == pytest.approx(last_out, abs=2e-5)
    assert 2.5 < settling < 4.0 / (zeta * wn) + 0.5


def _metrics(e1, u, *, tc=0.05, step=None, x1=None, t=None, duration=None, cost=None,
             diverged=False):
    e1 = np.asarray(e1, dtype=float)
    n = e1.size
    t_control = np.arange(n) * tc
    if t is None:
        t = t_control
        x1 = 1.0 - e1 if x1 is None else x1
    return compute_metrics(
        cost=float(np.abs(e1).sum()) if cost is None else cost, diverged=diverged,
        control_period=tc, t_control=t_control, e1=e1, u=np.asarray(u, dtype=float), t=t,
        x1=np.asarray(x1, dtype=float), step=step, duration=duration or n * tc)


def test_integral_error_definitions():
    e1 = np.array([1.0, -0.5, 0.25, 0.0, -0.1])
    m = _metrics(e1, [3.0, -7.0, 1.0, 0.0, 2.0])
    tc = 0.05
    t = np.arange(5) * tc
    assert m.cost == pytest.approx(1.85)
    assert m.iae == pytest.approx(tc * 1.85)
    assert m.ise == pytest.approx(tc * (1 + 0.25 + 0.0625 + 0.01))
    assert m.itae == pytest.approx(tc * float(np.sum(t * np.abs(e1))))
    assert m.final_error == pytest.approx(0.1)  # |e1| at the last control sample
    assert m.peak_torque == 7.0
    assert m.overshoot_pct is None and m.settling_time_s is None  # not a step


def test_diverged_metrics():
    m = _metrics([1.0, 2.0], [5.0, -9.0], cost=math.inf, diverged=True)
    assert m.diverged and m.cost == math.inf and m.iae == math.inf and m.ise == math.inf
    assert m.overshoot_pct is None and m.settling_time_s is None and m.final_error is None
    assert m.peak_torque == 9.0
    d = m.to_dict()
    assert d["cost"] is None and d["iae"] is None and d["diverged"] is True
    json.dumps(d, allow_nan=False)


def test_to_dict_keys():
    m = _metrics([0.5], [1.0])
    assert set(m.to_dict()) == {"cost", "diverged", "iae", "ise", "itae", "overshoot_pct",
                                "settling_time_s", "final_error", "peak_torque"}
    assert isinstance(m, Metrics)


def test_metrics_of_a_simulated_step_episode():
    traj = simulate(paper_preset("fuzzy-fuzzy"))
    m = traj.metrics
    e1 = traj.signals["e1"]
    assert m.cost == pytest.approx(np.abs(e1).sum(), rel=1e-14)
    assert m.iae == pytest.approx(0.05 * m.cost, rel=1e-14)
    assert m.final_error == abs(e1[-1])  # t_199 = 9.95 s, not t = 10 s
    assert m.final_error == abs(1.0 - traj.states[1990, 0])
    assert m.peak_torque == np.max(np.abs(traj.signals["u"]))
    # step metrics on the Euler grid for t < 10 s, target 1 from x1(0) = 0
    keep = traj.t < 10.0 - 1e-12
    x1, t = traj.states[keep, 0], traj.t[keep]
    assert m.overshoot_pct == pytest.approx(100 * max(0.0, x1.max() - 1.0), rel=1e-12)
    outside = np.flatnonzero(np.abs(x1 - 1.0) > 0.02)
    assert m.settling_time_s == pytest.approx(t[outside[-1] + 1])
    assert 0.3 < m.settling_time_s < 2.0 and m.overshoot_pct > 1.0


def test_metrics_from_nonzero_initial_angle():
    traj = simulate(paper_preset("pd-pd"), x0=(0.5, 0.0, 0.55, 0.0))
    keep = traj.t < 10.0 - 1e-12
    ov, st = step_metrics(traj.t[keep], traj.states[keep, 0], 1.0, 0.5)
    assert (traj.metrics.overshoot_pct, traj.metrics.settling_time_s) == (ov, st)


def test_sine_has_no_step_metrics():
    m = simulate(paper_preset("pd-pd"), reference="sine").metrics
    assert m.overshoot_pct is None and m.settling_time_s is None
    assert m.final_error is not None and m.final_error >= 0


@pytest.mark.parametrize(("reference", "config"), [
    (Reference("step"), SimConfig(duration=20.0)),
    (Reference("step", switch_time=5.0), SimConfig()),
])
def test_step_metrics_ignore_the_return_to_zero(reference, config):
    traj = simulate(paper_preset("pd-pd"), reference=reference, config=config)
    switch = reference.switch_time
    keep = traj.t < switch - 1e-12
    ov, st = step_metrics(traj.t[keep], traj.states[keep, 0], 1.0, 0.0)
    assert st is not None
    assert traj.metrics.settling_time_s == st
    assert traj.metrics.overshoot_pct == ov
