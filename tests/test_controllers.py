"""Controllers (docs/method.md §4): control laws by hand, gains files and presets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flexjoint import (
    CONTROLLERS,
    GAIN_FIELDS,
    ControllerSpec,
    FLRBounds,
    PlantParams,
    control,
    load_gains,
    paper_preset,
)
from flexjoint.errors import ConfigError, FlexjointError, ParameterError

PI = math.pi
MGL = 1.2756 * 9.8 * 0.4  # 5.000352 N·m
# Singletons c_j = l + j (u - l) / 4 of the paper's bounds (docs/method.md §4.5), by hand:
FLR1_KP = [15.27, 8.55, 1.83, -4.89, -11.61]
FLR1_KD = [0.1, -0.732, -1.564, -2.396, -3.228]
FLR2_KP = [2.997, -1.98725, -6.9715, -11.95575, -16.94]
FLR2_KD = [0.9537, 0.690275, 0.42685, 0.163425, -0.1]


def approx(v):
    return pytest.approx(v, rel=1e-12, abs=1e-12)


def test_singletons_typed_above_are_the_spec_formula(spec_paper_values):
    for table, bounds in ((FLR1_KP, spec_paper_values["flr1"]["kp"]),
                          (FLR1_KD, spec_paper_values["flr1"]["kd"]),
                          (FLR2_KP, spec_paper_values["flr2"]["kp"]),
                          (FLR2_KD, spec_paper_values["flr2"]["kd"])):
        lo, hi = bounds
        assert table == [pytest.approx(lo + j * (hi - lo) / 4, abs=1e-12) for j in range(5)]


# ---- control laws at hand-computed states ---------------------------------------------

def test_single_pd_by_hand():
    out = control([0, 0, 0, 0], 1.0, 0.0, paper_preset("single-pd"))
    assert out.u == approx(117.0)
    assert math.isnan(out.x3d)
    assert (out.dkp1, out.dkd1, out.dkp2, out.dkd2) == (0.0, 0.0, 0.0, 0.0)
    # e1 = 1 - 0.4 = 0.6, e2 = 0.5 - (-0.3) = 0.8; motor state is ignored
    out = control([0.4, -0.3, 7.0, -9.0], 1.0, 0.5, paper_preset("single-pd"))
    assert out.u == approx(117.0 * 0.6 + 29.99 * 0.8)


def test_pd_pd_by_hand_at_rest():
    out = control([0, 0, 0, 0], 1.0, 0.0, paper_preset("pd-pd"))
    u_pd1 = 52.19 * 1.0
    x3d = u_pd1 * 1.0 / 100.0 + 0.0 + MGL / 100.0  # 0.57190352
    u = 144.5 * x3d + 8.636 * 0.0 + u_pd1 * 1.0 + MGL  # 139.83041064
    assert out.x3d == approx(0.57190352)
    assert out.u == approx(139.83041064)
    assert (out.x3d, out.u) == (approx(x3d), approx(u))
    assert (out.dkp1, out.dkd1, out.dkp2, out.dkd2) == (0.0, 0.0, 0.0, 0.0)


def test_pd_pd_by_hand_general_state_and_plant():
    p = PlantParams(g=9.81, m=1.4, l=0.35, I_l=0.8, I_m=0.37, k=120.0, mu=0.25)
    x = [0.4, -0.3, 0.2, 0.6]
    out = control(x, 1.0, 0.25, paper_preset("pd-pd"), p)
    e1, e2 = 0.6, 0.55
    u_pd1 = 52.19 * e1 + 10.18 * e2
    grav = 1.4 * 9.81 * 0.35 * math.cos(0.4)
    x3d = u_pd1 * 0.8 / 120.0 + 0.4 + grav / 120.0
    e3, e4 = x3d - 0.2, -0.6
    u = 144.5 * e3 + 8.636 * e4 + u_pd1 * 0.8 + grav
    assert out.x3d == approx(x3d)
    assert out.u == approx(u)


def _fuzzy_at_rest_expected(name):
    """State 0, x1d = 1: e1 = 1 fires ZE (1 - 2/π) and PS (2/π); e2 = 0 fires ZE."""
    g = 2.0 / PI
    dkp1 = dkd1 = dkp2 = dkd2 = 0.0
    if name in ("fuzzy-fuzzy", "fuzzy-pd"):
        dkp1 = (1 - g) * FLR1_KP[2] + g * FLR1_KP[3]  # Δkp rules ZE/ZE = ZE, PS/ZE = PS
        dkd1 = (1 - g) * FLR1_KD[2] + g * FLR1_KD[1]  # Δkd rules ZE/ZE = ZE, PS/ZE = NS
    u_pd1 = (52.19 + dkp1) * 1.0
    x3d = u_pd1 / 100.0 + MGL / 100.0
    e3 = x3d  # in (0, π/2): ZE with 1 - e3/(π/2), PS with e3/(π/2); e4 = 0 -> ZE
    if name in ("fuzzy-fuzzy", "pd-fuzzy"):
        h = e3 / (PI / 2)
        dkp2 = (1 - h) * FLR2_KP[2] + h * FLR2_KP[3]
        dkd2 = (1 - h) * FLR2_KD[2] + h * FLR2_KD[1]
    u = (144.5 + dkp2) * e3 + u_pd1 + MGL
    return u, x3d, dkp1, dkd1, dkp2, dkd2


@pytest.mark.parametrize("name", ["fuzzy-fuzzy", "fuzzy-pd", "pd-fuzzy", "pd-pd"])
def test_fuzzy_variants_by_hand_at_rest(name):
    out = control([0, 0, 0, 0], 1.0, 0.0, paper_preset(name))
    u, x3d, dkp1, dkd1, dkp2, dkd2 = _fuzzy_at_rest_expected(name)
    assert out.dkp1 == approx(dkp1) and out.dkd1 == approx(dkd1)
    assert out.dkp2 == approx(dkp2) and out.dkd2 == approx(dkd2)
    assert out.x3d == approx(x3d)
    assert out.u == approx(u)


def test_fuzzy_fuzzy_by_hand_at_peaks():
    # e1 = π/2 (PS), e2 = 2.5 (PS): Δkp1 = PS, Δkd1 = NS.
    dkp1, dkd1 = FLR1_KP[3], FLR1_KD[1]
    u_pd1 = (52.19 + dkp1) * (PI / 2) + (10.18 + dkd1) * 2.5
    x3d = u_pd1 / 100.0 + MGL / 100.0
    # choose x3 so that e3 = -π/2 (NS) and x4 = -5 so that e4 = 5 (PB)
    x = [0.0, 0.0, x3d + PI / 2, -5.0]
    out = control(x, PI / 2, 2.5, paper_preset("fuzzy-fuzzy"))
    dkp2, dkd2 = FLR2_KP[3], FLR2_KD[1]  # rules NS/PB: Δkp = PS, Δkd = NS
    u = (144.5 + dkp2) * (-PI / 2) + (8.636 + dkd2) * 5.0 + u_pd1 + MGL
    assert (out.dkp1, out.dkd1) == (approx(dkp1), approx(dkd1))
    assert (out.dkp2, out.dkd2) == (approx(dkp2), approx(dkd2))
    assert out.x3d == approx(x3d)
    assert out.u == approx(u)


def test_fuzzy_inputs_are_clipped_in_the_law():
    # Huge errors behave like errors at the domain edge (the FLR outputs saturate).
    far = control([-50.0, 40.0, 0.0, 0.0], 0.0, 0.0, paper_preset("fuzzy-pd"))
    # e1 = 50 -> PB, e2 = -40 -> NB: Δkp1 = ZE, Δkd1 = ZE
    assert far.dkp1 == approx(FLR1_KP[2]) and far.dkd1 == approx(FLR1_KD[2])


def test_control_domains_are_configurable():
    # With a wide e-domain e1 = 1 fires ZE mostly; the output changes accordingly.
    spec = paper_preset("fuzzy-pd")
    out = control([0, 0, 0, 0], 1.0, 0.0, spec, e_domain=(-4.0, 4.0))
    g = 1.0 / 2.0  # peaks at -4, -2, 0, 2, 4: e1 = 1 is half ZE, half PS
    assert out.dkp1 == approx((1 - g) * FLR1_KP[2] + g * FLR1_KP[3])


# ---- presets and gains files ----------------------------------------------------------

@pytest.mark.parametrize("name", CONTROLLERS)
def test_paper_preset_is_spec_table(name, spec_paper_values):
    s = load_gains("paper", name)
    assert s == paper_preset(name)
    assert s.name == name
    v = spec_paper_values
    if name == "single-pd":
        assert (s.kp, s.kd) == (v["kp"], v["kd"])
    else:
        assert (s.kp1, s.kd1, s.kp2, s.kd2) == (v["kp1"], v["kd1"], v["kp2"], v["kd2"])
    if name in ("fuzzy-fuzzy", "fuzzy-pd"):
        assert (s.flr1.kp, s.flr1.kd) == (v["flr1"]["kp"], v["flr1"]["kd"])
    if name in ("fuzzy-fuzzy", "pd-fuzzy"):
        assert (s.flr2.kp, s.flr2.kd) == (v["flr2"]["kp"], v["flr2"]["kd"])


def test_gain_vector_layout():
    s = paper_preset("fuzzy-fuzzy")
    arr = s.to_array()
    assert arr.shape == (14,) and len(GAIN_FIELDS) == 14
    d = dict(zip(GAIN_FIELDS, arr.tolist(), strict=True))
    assert (d["kp1"], d["kd2"], d["flr1_kp_l"], d["flr1_kd_u"], d["flr2_kp_u"], d["flr2_kd_l"]) == (
        52.19, 8.636, 15.27, -3.228, -16.94, 0.9537)
    assert (d["kp"], d["kd"]) == (117.0, 29.99)
    assert ControllerSpec.from_flat("fuzzy-fuzzy", d) == s
    bare = ControllerSpec("pd-pd", kp1=1.0, kd1=2.0, kp2=3.0, kd2=4.0)
    np.testing.assert_array_equal(bare.to_array()[4:], 0.0)


@pytest.mark.parametrize("name", CONTROLLERS)
def test_toml_round_trip_preset(name, tmp_path):
    spec = paper_preset(name)
    path = tmp_path / "g.toml"
    path.write_text(spec.to_toml(), encoding="utf-8")
    back = load_gains(path, name)
    assert back == spec
    np.testing.assert_array_equal(back.to_array(), spec.to_array())


gain = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(vals=st.lists(gain, min_size=14, max_size=14), name=st.sampled_from(CONTROLLERS))
def test_toml_round_trip_random_gains(vals, name, tmp_path_factory):
    spec = ControllerSpec.from_flat(name, dict(zip(GAIN_FIELDS, vals, strict=True)))
    path = tmp_path_factory.mktemp("rt") / "g.toml"
    path.write_text(spec.to_toml(), encoding="utf-8")
    back = load_gains(str(path), name)
    assert back == spec
    assert back.to_array().tobytes() == spec.to_array().tobytes()


def _write(tmp_path, text):
    p = tmp_path / "g.toml"
    p.write_text(text, encoding="utf-8")
    return p


PDPD = "kp1 = 1.0\nkd1 = 2.0\nkp2 = 3.0\nkd2 = 4.0\n"
FLR = "[flr1]\nkp = [1.0, -1.0]\nkd = [0.5, -0.5]\n[flr2]\nkp = [2.0, -2.0]\nkd = [0.1, -0.1]\n"


def test_minimal_files_load(tmp_path):
    s = load_gains(_write(tmp_path, PDPD), "pd-pd")
    assert (s.kp1, s.kd1, s.kp2, s.kd2) == (1.0, 2.0, 3.0, 4.0)
    s = load_gains(_write(tmp_path, PDPD + FLR), "fuzzy-fuzzy")
    assert s.flr2.kd == (0.1, -0.1)
    s = load_gains(_write(tmp_path, "kp = 3\nkd = 1\n"), "single-pd")
    assert (s.kp, s.kd) == (3.0, 1.0) and isinstance(s.kp, float)


@pytest.mark.parametrize(("text", "name", "msg"), [
    (PDPD + "kp3 = 1.0\n", "pd-pd", "kp3"),                      # unknown top-level key
    (PDPD + FLR + "extra = 1\n", "fuzzy-fuzzy", "extra"),
    (PDPD + FLR.replace("kd = [0.5, -0.5]", "kd = [0.5, -0.5]\nki = [1, 2]"), "fuzzy-pd", "ki"),
    (PDPD + "[flr3]\nkp = [1, 2]\nkd = [1, 2]\n", "pd-pd", "flr3"),
])
def test_unknown_keys_are_errors(tmp_path, text, name, msg):
    with pytest.raises(ConfigError, match=msg):
        load_gains(_write(tmp_path, text), name)


@pytest.mark.parametrize(("text", "name", "msg"), [
    ("kp1 = 1.0\nkd1 = 2.0\nkp2 = 3.0\n", "pd-pd", "kd2"),
    (PDPD, "fuzzy-fuzzy", "flr1"),
    (PDPD + "[flr1]\nkp = [1.0, -1.0]\nkd = [0.5, -0.5]\n", "fuzzy-fuzzy", "flr2"),
    (PDPD + "[flr1]\nkp = [1.0, -1.0]\n", "fuzzy-pd", "kd"),
    (PDPD, "single-pd", "kp"),
    ("kp = 1.0\n", "single-pd", "kd"),
])
def test_missing_required_keys_are_errors(tmp_path, text, name, msg):
    with pytest.raises(ConfigError, match=msg):
        load_gains(_write(tmp_path, text), name)


@pytest.mark.parametrize("value", ['"abc"', "true", "nan", "inf", "-inf", "[1.0]", "{a = 1}",
                                   "1979-05-27"])
def test_non_numeric_or_non_finite_gain_is_error(tmp_path, value):
    with pytest.raises(ConfigError, match="kp1"):
        load_gains(_write(tmp_path, PDPD.replace("kp1 = 1.0", f"kp1 = {value}")), "pd-pd")


@pytest.mark.parametrize("pair", ["[1.0]", "[1.0, 2.0, 3.0]", "[]", "1.0", '"ab"', '["a", 1]',
                                  "[1.0, nan]"])
def test_bad_flr_pair_is_config_error(tmp_path, pair):
    text = PDPD + FLR.replace("kp = [1.0, -1.0]", f"kp = {pair}")
    with pytest.raises(ConfigError):
        load_gains(_write(tmp_path, text), "fuzzy-fuzzy")


def test_unreadable_files_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_gains(tmp_path / "missing.toml", "pd-pd")
    with pytest.raises(ConfigError, match="directory"):
        load_gains(tmp_path, "pd-pd")
    with pytest.raises(ConfigError, match="TOML"):
        load_gains(_write(tmp_path, "kp1 = = 1"), "pd-pd")
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(b"kp1 = 1.0 # \xe9\n")
    with pytest.raises(ConfigError):
        load_gains(bad, "pd-pd")


def test_unknown_controller_is_config_error():
    with pytest.raises(ConfigError, match="pid"):
        load_gains("paper", "pid")
    with pytest.raises(ConfigError):
        ControllerSpec("fuzzy")
    assert issubclass(ConfigError, FlexjointError) and issubclass(ConfigError, ValueError)


@pytest.mark.parametrize("bad", [math.nan, math.inf, "1", None])
def test_spec_rejects_bad_gain_values(bad):
    if bad is None:
        with pytest.raises(ConfigError, match="kd2"):
            ControllerSpec("pd-pd", kp1=1.0, kd1=1.0, kp2=1.0, kd2=bad)
    else:
        with pytest.raises(ParameterError, match="kd2"):
            ControllerSpec("pd-pd", kp1=1.0, kd1=1.0, kp2=1.0, kd2=bad)
    with pytest.raises(FlexjointError):
        FLRBounds(kp=(1.0, bad), kd=(1.0, 2.0))


def test_flr_bounds_worst_case_and_with_flat():
    b = FLRBounds(kp=(15.27, -11.61), kd=(0.1, -3.228))
    assert b.worst_case == (-11.61, -3.228)
    s = paper_preset("fuzzy-fuzzy").with_flat(flr1_kp_l=1.5)
    assert s.flr1.kp == (1.5, -11.61)
    with pytest.raises(ConfigError):
        paper_preset("fuzzy-fuzzy").with_flat(kp9=1.0)
    with pytest.raises(ConfigError, match="flr1"):
        ControllerSpec.from_flat("fuzzy-fuzzy", {"kp1": 1, "kd1": 1, "kp2": 1, "kd2": 1,
                                                 "flr1_kp_l": 1.0})
