"""Disturbance models (docs/method.md §2) and the kernel's copy of NumPy's default_rng stream."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexjoint import Disturbance, SimConfig, paper_preset, simulate, simulate_batch
from flexjoint._rng import pcg64_doubles
from flexjoint.errors import ConfigError, ParameterError

SEEDS = [0, 1, 2, 42, 2**31 - 1, 2**32, 2**32 + 1, 123456789012345678, 2**62, 2**63 - 1]


@pytest.mark.parametrize("seed", SEEDS)
def test_pcg64_stream_equals_numpy(seed):
    n = 4 * 257 + 3  # crosses many 4-word buffer refills
    ours = pcg64_doubles(np.uint64(seed), n)
    theirs = np.random.default_rng(seed).random(n)
    assert ours.tobytes() == theirs.tobytes()


def test_pcg64_streams_differ_between_seeds():
    a = pcg64_doubles(np.uint64(0), 64)
    b = pcg64_doubles(np.uint64(1), 64)
    assert not np.any(a == b)
    assert np.all((a >= 0) & (a < 1))


@pytest.mark.parametrize("seed", [0, 9, 2**63 - 1])
def test_sample_is_what_the_kernel_used(seed):
    dist = Disturbance("uniform")
    traj = simulate(paper_preset("fuzzy-fuzzy"), disturbance=dist, seed=seed)
    used = traj.disturbance_values
    assert used.shape == (2000, 2)
    assert used.tobytes() == dist.sample(seed, 2000).tobytes()
    numpy_direct = np.random.default_rng(seed).uniform(-10, 10, size=(2000, 2))
    assert used.tobytes() == numpy_direct.tobytes()
    assert np.all(np.abs(used) <= 10.0)


def test_asymmetric_amplitudes():
    dist = Disturbance("uniform", amplitude=2.0, amplitude2=0.5)
    assert dist.amplitudes == (2.0, 0.5)
    traj = simulate(paper_preset("pd-pd"), disturbance=dist, seed=3)
    d = traj.disturbance_values
    assert d.tobytes() == dist.sample(3, 2000).tobytes()
    assert np.abs(d[:, 0]).max() > 1.5 and np.abs(d[:, 1]).max() <= 0.5
    r = np.random.default_rng(3).random((2000, 2))
    np.testing.assert_allclose(d, np.column_stack([-2 + 4 * r[:, 0], -0.5 + 1.0 * r[:, 1]]),
                               rtol=0, atol=1e-15)


def test_control_redraw_holds_d_over_each_period():
    seed = 5
    dist = Disturbance("uniform", redraw="control")
    traj = simulate(paper_preset("fuzzy-fuzzy"), disturbance=dist, seed=seed)
    d = traj.disturbance_values.reshape(200, 10, 2)
    assert np.all(d == d[:, :1, :])
    np.testing.assert_array_equal(d[:, 0, :], dist.sample(seed, 200))
    np.testing.assert_array_equal(
        d[:, 0, :], np.random.default_rng(seed).uniform(-10, 10, size=(200, 2)))
    # ... and it differs from per-Euler redraw
    euler = simulate(paper_preset("fuzzy-fuzzy"), disturbance="uniform", seed=seed)
    assert euler.cost != traj.cost


def test_same_seed_same_trajectory_different_seed_different():
    spec = paper_preset("fuzzy-fuzzy")
    a = simulate(spec, disturbance="uniform", seed=11)
    b = simulate(spec, disturbance="uniform", seed=11)
    c = simulate(spec, disturbance="uniform", seed=12)
    assert a.states.tobytes() == b.states.tobytes() and a.cost == b.cost
    assert a.disturbance_values.tobytes() == b.disturbance_values.tobytes()
    assert not np.any(a.disturbance_values == c.disturbance_values)
    assert a.cost != c.cost


def test_none_is_zero_and_seed_independent():
    spec = paper_preset("pd-pd")
    a = simulate(spec, disturbance="none", seed=1)
    b = simulate(spec, disturbance="none", seed=2)
    assert np.all(a.disturbance_values == 0.0)
    assert a.states.tobytes() == b.states.tobytes()


def test_batch_episodes_draw_from_their_own_seed():
    seeds = [4, 0, 2**63 - 1]
    res = simulate_batch(paper_preset("pd-pd"), seeds=seeds, disturbance="uniform", record=True)
    for b, s in enumerate(seeds):
        assert res.disturbance_values[b].tobytes() == Disturbance("uniform").sample(s, 2000).tobytes()


@pytest.mark.parametrize(("dist", "formula"), [
    (Disturbance("step", amplitude=3.0, amplitude2=-1.0, t0=2.5),
     lambda t: np.where(t[:, None] >= 2.5, [3.0, -1.0], 0.0)),
    (Disturbance("sine", amplitude=2.0, frequency=0.5, phase=0.3),
     lambda t: np.column_stack([2.0 * np.sin(2 * np.pi * 0.5 * t + 0.3)] * 2)),
    (Disturbance("pulse", amplitude=5.0, amplitude2=4.0, t0=1.0, width=0.2),
     lambda t: np.where(((t >= 1.0) & (t < 1.2))[:, None], [5.0, 4.0], 0.0)),
])
def test_deterministic_kinds_shape(dist, formula):
    traj = simulate(paper_preset("pd-pd"), disturbance=dist, seed=0)
    t = np.arange(2000) * 0.005  # Euler-step times t_j = j dt
    np.testing.assert_allclose(traj.disturbance_values, formula(t), rtol=0, atol=1e-12)
    assert not dist.is_random
    other = simulate(paper_preset("pd-pd"), disturbance=dist, seed=99)
    assert other.states.tobytes() == traj.states.tobytes()


def test_pulse_and_step_move_the_link():
    base = simulate(paper_preset("pd-pd"))
    kick = simulate(paper_preset("pd-pd"), disturbance=Disturbance("pulse", amplitude=50.0, t0=5.0))
    before = base.t < 5.0
    np.testing.assert_array_equal(kick.states[before], base.states[before])
    assert np.max(np.abs(kick.states[:, 0] - base.states[:, 0])) > 1e-3


@pytest.mark.parametrize(("kwargs", "err"), [
    ({"kind": "gaussian"}, ConfigError),
    ({"kind": "uniform", "redraw": "step"}, ConfigError),
    ({"kind": "uniform", "amplitude": -1.0}, ConfigError),
    ({"kind": "uniform", "amplitude2": -1.0}, ConfigError),
    ({"kind": "uniform", "amplitude": math.nan}, ParameterError),
    ({"kind": "pulse", "width": 0.0}, ParameterError),
    ({"kind": "sine", "frequency": math.inf}, ParameterError),
])
def test_invalid_models(kwargs, err):
    with pytest.raises(err):
        Disturbance(**kwargs)


def test_from_mapping_and_zero_amplitude():
    with pytest.raises(ConfigError, match="amp"):
        Disturbance.from_mapping({"kind": "uniform", "amp": 1.0})
    d = Disturbance.from_mapping({"kind": "uniform", "amplitude": 0.0})
    traj = simulate(paper_preset("pd-pd"), disturbance=d, seed=1)
    assert np.all(traj.disturbance_values == 0.0)
    assert traj.cost == simulate(paper_preset("pd-pd")).cost


def test_disturbance_on_other_grid():
    cfg = SimConfig(dt=0.0025, control_period=0.05)
    traj = simulate(paper_preset("pd-pd"), disturbance="uniform", seed=8, config=cfg)
    assert traj.disturbance_values.shape == (4000, 2)
    assert traj.disturbance_values.tobytes() == Disturbance("uniform").sample(8, 4000).tobytes()


def test_widening_multiply_equals_python_integers():
    """The one-instruction 128-bit product (_mulhi) against 32-bit pieces and exact ints."""
    import numba

    from flexjoint._rng import _mulhi, _mulhi_32

    @numba.njit
    def both(a, b):
        o1, o2 = np.empty_like(a), np.empty_like(a)
        for i in range(a.size):
            o1[i], o2[i] = _mulhi(a[i], b[i]), _mulhi_32(a[i], b[i])
        return o1, o2

    rng = np.random.default_rng(3)
    a = rng.integers(0, 2**64 - 1, 2000, dtype=np.uint64, endpoint=True)
    b = rng.integers(0, 2**64 - 1, 2000, dtype=np.uint64, endpoint=True)
    a[:3] = [0, 1, 2**64 - 1]
    b[:3] = [2**64 - 1, 2**64 - 1, 2**64 - 1]
    hi, hi32 = both(a, b)
    assert np.array_equal(hi, hi32)
    assert [int(h) for h in hi] == [(int(x) * int(y)) >> 64 for x, y in zip(a, b, strict=True)]
