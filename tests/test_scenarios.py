"""Real-machine effects in the kernel against an independent plain-Python loop.

The oracle below extends the plain-Python episode of ``tests/test_kernel.py`` with the
effects of :mod:`flexjoint.scenarios`, written again from their description: sensor noise
drawn with NumPy's own ``Generator`` on the spawned stream (Marsaglia's polar method in
plain Python), encoder quantization, input delay, saturation, slew-rate limit, and a
controller model separate from the plant. Plant randomization is checked against NumPy's
generator the same way.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flexjoint import Disturbance, SimConfig, paper_preset, simulate, simulate_batch
from flexjoint.errors import ConfigError, ParameterError
from flexjoint.plant import PLANT_FIELDS, PlantParams
from flexjoint.scenarios import SCENARIOS, Randomization, Scenario
from test_kernel import PLANT_DEFAULT, numpy_uniform, ref_control, ref_rhs

GAINS = {
    name: {**paper_preset(name).to_mapping()}
    for name in ("pd-pd", "fuzzy-fuzzy", "single-pd", "fuzzy-pd", "pd-fuzzy")
}


# The ziggurat of flexjoint._rng, written again from Doornik (2005): the 128 block edges are
# rebuilt here from R and V with math's exp/log/sqrt (the module writes them out as literals).
ZIG_R, ZIG_V, ZIG_C = 3.442619855899, 9.91256303526217e-3, 128


def _zig_edges() -> list[float]:
    x = [0.0] * (ZIG_C + 1)
    f = math.exp(-0.5 * ZIG_R * ZIG_R)
    x[0], x[1] = ZIG_V / f, ZIG_R
    for i in range(2, ZIG_C):
        x[i] = math.sqrt(-2.0 * math.log(ZIG_V / x[i - 1] + f))
        f = math.exp(-0.5 * x[i] * x[i])
    return x


ZIG_EDGES = _zig_edges()


def zig_normal(bitgen: np.random.PCG64) -> float:
    """One ziggurat normal from a NumPy PCG64 bit generator's raw outputs (plain Python)."""
    x = ZIG_EDGES

    def double() -> float:
        return float(int(bitgen.random_raw()) >> 11) * 2.0**-53

    while True:
        w = int(bitgen.random_raw())
        i = w & 0x7F
        u = 2.0 * (float(w >> 11) * 2.0**-53) - 1.0
        if abs(u) < x[i + 1] / x[i]:
            return u * x[i]
        if i == 0:
            while True:
                a, b = double(), double()
                t = math.log(1.0 - a) / ZIG_R
                if -2.0 * math.log(1.0 - b) >= t * t:
                    return (t - ZIG_R) if u < 0 else (ZIG_R - t)
        v = u * x[i]
        f0 = math.exp(-0.5 * (x[i] * x[i] - v * v))
        f1 = math.exp(-0.5 * (x[i + 1] * x[i + 1] - v * v))
        if f1 + double() * (f0 - f1) < 1.0:
            return v


def test_ziggurat_edges_and_stream_match_the_written_out_algorithm():
    from flexjoint._rng import ZIG_X, normals_key

    np.testing.assert_allclose(ZIG_X, ZIG_EDGES, rtol=1e-15, atol=0)
    for seed in (0, 3, 2**40 + 1):
        bitgen = np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(1,)))
        want = [zig_normal(bitgen) for _ in range(3000)]  # includes tail and wedge draws
        np.testing.assert_allclose(normals_key(np.uint64(seed), np.uint64(1), 3000), want, rtol=1e-14, atol=1e-15)


def test_ziggurat_draws_are_standard_normal():
    from scipy import stats

    from flexjoint._rng import normals_key

    z = normals_key(np.uint64(11), np.uint64(1), 400_000)
    assert stats.kstest(z, "norm").pvalue > 1e-3
    assert abs(z.mean()) < 0.01 and abs(z.std() - 1.0) < 0.01
    assert np.mean(np.abs(z) > ZIG_R) == pytest.approx(2 * stats.norm.sf(ZIG_R), rel=0.15)  # the tail is sampled


def effects_episode(
    name: str, seed: int, *, plant: dict, model: dict, gains: dict | None = None, noise=(0.0, 0.0, 0.0, 0.0),
    quant: float = 0.0,
    delay: int = 0, u_max: float = math.inf, slew: float = math.inf, disturbance: bool = True,
    dt: float = 0.005, spc: int = 10, n_control: int = 200,
):
    """The sampled-data loop with every real-machine effect, plain Python."""
    tc = spc * dt
    d = numpy_uniform(seed, n_control * spc) if disturbance else np.zeros((n_control * spc, 2))
    noise_bits = np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(1,)))
    x = [0.0, 0.0, 0.0, 0.0]
    cost = 0.0
    commands: list[float] = []
    applied: list[float] = []
    u_prev = 0.0
    j = 0
    for n in range(n_control):
        x1d = 1.0 if n * tc < 10.0 else 0.0
        cost += abs(x1d - x[0])
        xm = list(x)
        if any(noise):
            z = [zig_normal(noise_bits) for _ in range(4)]
            xm = [xm[k] + noise[k] * z[k] for k in range(4)]
        if quant > 0:
            for k in (0, 2):
                xm[k] = quant * math.floor(xm[k] / quant + 0.5)
        u_cmd = ref_control(name, xm, x1d, 0.0, gains or GAINS[name], model)[0]
        commands.append(u_cmd)
        u = commands[n - delay] if n >= delay else 0.0
        u = min(max(u, -u_max), u_max)
        if slew < math.inf:
            u = min(max(u, u_prev - slew * tc), u_prev + slew * tc)
            u_prev = u
        applied.append(u)
        for _ in range(spc):
            f = ref_rhs(x, u, float(d[j, 0]), float(d[j, 1]), plant)
            new = [x[i] + dt * f[i] for i in range(4)]
            if not all(math.isfinite(v) and abs(v) <= 1e6 for v in new):
                return math.inf, True, applied
            x = new
            j += 1
    return cost, False, applied


MODEL = {**PLANT_DEFAULT, "m": 1.2756 * 1.1, "k": 90.0, "I_l": 0.95}


@pytest.mark.parametrize("name", ["pd-pd", "fuzzy-fuzzy", "single-pd"])
@pytest.mark.parametrize("case", [
    {"noise": (2e-3, 2e-2, 2e-3, 2e-2)},
    {"quant": 2 * math.pi / 4096},
    {"u_max": 120.0},
    {"slew": 4000.0},
    {"model": MODEL},
    {"noise": (1e-3, 1e-2, 1e-3, 1e-2), "quant": 1e-3, "u_max": 150.0, "slew": 3000.0, "model": MODEL},
])
def test_effects_match_the_plain_python_loop(name, case):
    n_control = 60
    cfg = SimConfig(duration=n_control * 0.05)
    kw = dict(case)
    model = kw.pop("model", PLANT_DEFAULT)
    sc = Scenario(
        torque_limit=kw.get("u_max", math.inf), slew_limit=kw.get("slew", math.inf),
        sensor_noise=kw.get("noise", (0.0,) * 4), quantization=kw.get("quant", 0.0),
        model_plant=None if model is PLANT_DEFAULT else PlantParams(**model),
    )
    seeds = [3, 11]
    res = simulate_batch(paper_preset(name), seeds=seeds, disturbance="uniform", scenario=sc, config=cfg,
                         record=True)
    for b, seed in enumerate(seeds):
        cost, diverged, applied = effects_episode(name, seed, plant=PLANT_DEFAULT, model=model,
                                                  n_control=n_control, **kw)
        assert bool(res.diverged[b]) == diverged
        if not diverged:
            assert res.cost[b] == pytest.approx(cost, rel=1e-12, abs=1e-12)
        tr = res.trajectory(b)
        np.testing.assert_allclose(tr.signals["u"], applied[: tr.signals["u"].size], rtol=1e-11, atol=1e-9)


@pytest.mark.parametrize("delay", [1, 3])
def test_delay_matches_the_plain_python_loop(delay):
    # With the published gains a delayed loop diverges within 2 s; these gains survive a
    # delay of three control periods (but not of one or two: both loops say so).
    spec = paper_preset("pd-pd").with_flat(kp1=20.0, kd1=6.0, kp2=60.0, kd2=3.0)
    cfg = SimConfig(duration=4.0)
    res = simulate_batch(spec, seeds=[5], disturbance="uniform", scenario=Scenario(delay=delay), config=cfg,
                         record=True)
    cost, diverged, applied = effects_episode("pd-pd", 5, plant=PLANT_DEFAULT, model=PLANT_DEFAULT,
                                              gains=spec.to_mapping(), delay=delay, n_control=cfg.n_control)
    assert diverged == bool(res.diverged[0]) == (delay == 1)
    if diverged:
        return
    assert res.cost[0] == pytest.approx(cost, rel=1e-12)
    tr = res.trajectory(0)
    assert np.all(tr.signals["u"][:delay] == 0.0)
    np.testing.assert_allclose(tr.signals["u"], applied, rtol=1e-11, atol=1e-12)
    np.testing.assert_array_equal(tr.signals["u"][delay:], tr.signals["u_cmd"][:-delay])


def test_everything_off_is_the_ideal_machine_bit_for_bit():
    spec = paper_preset("fuzzy-fuzzy")
    a = simulate_batch(spec, seeds=np.arange(6), disturbance="uniform", record=True)
    b = simulate_batch(spec, seeds=np.arange(6), disturbance="uniform", record=True, scenario=Scenario())
    np.testing.assert_array_equal(a.cost, b.cost)
    np.testing.assert_array_equal(a.states, b.states)
    assert simulate(spec).cost == 4.630107603935224  # the published fuzzy-fuzzy cost of this convention


def test_noise_has_its_own_stream():
    spec = paper_preset("pd-pd")
    quiet = simulate_batch(spec, seeds=[9], disturbance="uniform", record=True)
    noisy = simulate_batch(spec, seeds=[9], disturbance="uniform", record=True,
                           scenario=Scenario(sensor_noise=(1e-3, 1e-2, 1e-3, 1e-2)))
    np.testing.assert_array_equal(quiet.disturbance_values, noisy.disturbance_values)
    assert quiet.cost[0] != noisy.cost[0]


def test_kernel_torque_statistics_match_the_recorded_trajectory():
    spec = paper_preset("fuzzy-fuzzy")
    sc = Scenario(torque_limit=100.0, sensor_noise=(1e-3, 1e-2, 1e-3, 1e-2))
    res = simulate_batch(spec, seeds=[1, 2, 3], disturbance="uniform", scenario=sc, record=True)
    cfg = res.config
    for b in range(3):
        tr = res.trajectory(b)
        u = tr.signals["u"]
        assert res.peak_torque[b] == np.max(np.abs(u)) <= 100.0
        assert res.effort[b] == pytest.approx(np.sum(u * u) * cfg.control_period, rel=1e-12)
        x4 = tr.states[1:, 3].reshape(-1, cfg.steps_per_control)
        energy = np.sum(np.abs(u)[:, None] * np.abs(x4)) * cfg.dt
        assert res.energy[b] == pytest.approx(energy, rel=1e-12)


def test_threads_give_the_serial_numbers():
    spec = paper_preset("fuzzy-fuzzy")
    sc = Scenario.preset("medium")
    a = simulate_batch(spec, seeds=np.arange(64), scenario=sc, parallel=True)
    b = simulate_batch(spec, seeds=np.arange(64), scenario=sc, parallel=False)
    np.testing.assert_array_equal(a.cost, b.cost)
    np.testing.assert_array_equal(a.plants, b.plants)


# ------------------------------------------------------------------------ randomization

def numpy_randomized(rand: Randomization, nominal: np.ndarray, seed: int) -> np.ndarray:
    bits = np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(2,)))
    rng = np.random.Generator(bits)
    out = nominal.copy()
    for i, name in enumerate(PLANT_FIELDS):
        entry = rand.spec.get(name)
        if entry is None:
            continue
        if entry[0] == "pct":
            lo, hi = nominal[i] * (1 - entry[1] / 100), nominal[i] * (1 + entry[1] / 100)
            out[i] = rng.uniform(lo, hi)
        elif entry[0] == "uniform":
            out[i] = rng.uniform(entry[1], entry[2])
        else:
            while True:
                z = zig_normal(bits)
                v = entry[1] + entry[2] * z
                if v > 0:
                    break
            out[i] = v
    return out


def test_randomization_draws_numpy_streams():
    rand = Randomization({"m": ("pct", 20.0), "k": ("uniform", 80.0, 120.0), "I_m": ("normal", 0.3, 0.05),
                          "mu": ("pct", 50.0)})
    nominal = PlantParams().to_array()
    seeds = [0, 1, 7, 2**40 + 3]
    got = rand.draw(nominal, seeds)
    for b, seed in enumerate(seeds):
        np.testing.assert_array_equal(got[b], numpy_randomized(rand, nominal, seed))


def test_randomized_batch_uses_the_drawn_plants_and_the_nominal_model():
    spec = paper_preset("pd-pd")
    sc = Scenario(randomize=Randomization.percent(30))
    res = simulate_batch(spec, seeds=np.arange(5), scenario=sc)
    nominal = PlantParams().to_array()
    np.testing.assert_array_equal(res.model_plants, np.tile(nominal, (5, 1)))
    assert np.all(np.abs(res.plants[:, 1:] / nominal[1:] - 1) <= 0.3 + 1e-12)
    assert np.all(res.plants[:, 0] == nominal[0])  # g is not spread
    for b in range(5):  # each episode equals its drawn plant simulated with the nominal model
        one = simulate_batch(spec, plant=res.plants[b], seeds=[b], scenario=Scenario(model_plant=PlantParams()))
        assert one.cost[0] == res.cost[b]


@settings(max_examples=25, deadline=None)
@given(pct=st.floats(0.0, 99.0), seed=st.integers(0, 2**63 - 1))
def test_percent_spread_stays_in_its_band(pct, seed):
    got = Randomization.percent(pct).draw(PlantParams().to_array(), [seed])[0]
    nominal = PlantParams().to_array()
    assert np.all(got[1:] >= nominal[1:] * (1 - pct / 100) - 1e-12)
    assert np.all(got[1:] <= nominal[1:] * (1 + pct / 100) + 1e-12)


def test_randomization_file(tmp_path):
    path = tmp_path / "r.toml"
    path.write_text("[m]\npct = 20\n[k]\nlow = 80.0\nhigh = 120.0\n[I_m]\nmean = 0.3\nstd = 0.03\n")
    rand = Randomization.from_toml(path)
    assert rand.spec == {"m": ("pct", 20.0), "k": ("uniform", 80.0, 120.0), "I_m": ("normal", 0.3, 0.03)}
    assert Randomization.from_name(str(path)) == rand
    assert Randomization.from_name("15").spec["k"] == ("pct", 15.0)
    for bad, err in [("[x]\npct = 1\n", ConfigError), ("[m]\npct = 120\n", ParameterError),
                     ("[m]\nlow = 2.0\n", ConfigError), ("[m]\nlow = 2.0\nhigh = 1.0\n", ParameterError),
                     ("[m]\npct = 5\nfoo = 1\n", ConfigError), ("m = 3\n", ConfigError)]:
        path.write_text(bad)
        with pytest.raises(err):
            Randomization.from_toml(path)


# ----------------------------------------------------------------------------- validation

@pytest.mark.parametrize(("kwargs", "option"), [
    ({"torque_limit": -1.0}, "--torque-limit"),
    ({"torque_limit": float("nan")}, "--torque-limit"),
    ({"slew_limit": 0.0}, "--slew-limit"),
    ({"sensor_noise": (1.0, -1.0, 0.0, 0.0)}, "--sensor-noise"),
    ({"sensor_noise": (1.0, float("nan"), 0.0, 0.0)}, "--sensor-noise"),
    ({"sensor_noise": (1.0, 0.0)}, "--sensor-noise"),
    ({"quantization": -1e-3}, "--quantization"),
    ({"delay": -1}, "--delay"),
    ({"delay": 1.5}, "--delay"),
])
def test_bad_scenarios_name_the_option(kwargs, option):
    with pytest.raises((ParameterError, ConfigError), match=option):
        Scenario(**kwargs)


def test_a_delay_longer_than_the_episode_is_refused():
    with pytest.raises(ParameterError, match="--delay"):
        simulate_batch(paper_preset("pd-pd"), scenario=Scenario(delay=200))


def test_presets_are_json_safe_and_named():
    assert SCENARIOS[0] == "nominal"
    for name in SCENARIOS:
        sc = Scenario.preset(name)
        assert sc.name == name
        json.dumps(sc.to_dict(), allow_nan=False)
    assert Scenario.preset("nominal").is_ideal
    assert Scenario.preset("uniform").disturbance == Disturbance("uniform")
    with pytest.raises(ConfigError, match="unknown scenario"):
        Scenario.preset("impossible")
