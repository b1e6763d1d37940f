"""The arm's Gymnasium environment ``flexjoint/FlexibleJointArm-v0``.

Checked against Gymnasium's ``check_env`` (warnings as errors), against the simulator
(driven by the simulated torques, ``reset(seed)`` reproduces ``simulate`` bit for bit for
every disturbance model), and against the torque computation behind its default ``u_max``.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import flexjoint  # noqa: F401 - registers the environments
from flexjoint import Disturbance, Reference, SimConfig, simulate
from flexjoint.arm import ArmGains, ArmParams, arm_terms
from flexjoint.arm.env import ARM_ENV_ID, DEFAULT_ARM_U_MAX, FlexibleJointArmEnv, arm_obs_fields
from flexjoint.arm.tuning import arm_default_space
from flexjoint.errors import ConfigError, ParameterError

TWO = ArmParams.preset("two-link")


@pytest.mark.parametrize("kwargs", [{}, {"disturbance": "uniform", "render_mode": "rgb_array"},
                                    {"n": 3, "dtype": "float64", "reference": "quintic"}])
def test_gymnasium_check_env_without_warnings(kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(ARM_ENV_ID, **kwargs)
        check_env(env.unwrapped)
        env.close()


def test_spaces_follow_the_single_link_conventions():
    env = gym.make(ARM_ENV_ID)
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert env.observation_space.shape == (12,) and env.observation_space.dtype == np.float32
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and info["t"] == 0.0
    np.testing.assert_array_equal(obs[8:10], [1.0, 0.5])  # the documented default step
    assert arm_obs_fields(2)[8:] == ("q_d_1", "q_d_2", "q_d_dot_1", "q_d_dot_2")
    assert env.spec.max_episode_steps == 200
    assert gym.make(ARM_ENV_ID, n=4).action_space.shape == (4,)


@pytest.mark.parametrize("dist", [Disturbance("uniform"), Disturbance("uniform", redraw="control"),
                                  Disturbance("sine", amplitude=3.0, frequency=0.7), Disturbance("none")])
def test_reset_seed_reproduces_simulate_bit_for_bit(dist):
    g = ArmGains.preset("fuzzy-fuzzy")
    refs = [Reference("sine", amplitude=0.4), Reference("quintic", amplitude=-0.6)]
    tr = simulate(g, plant=TWO, reference=refs, disturbance=dist, seed=21)
    env = gym.make(ARM_ENV_ID, disturbance=dist, reference=refs, dtype="float64")
    env.reset(seed=99)  # an earlier episode; the seed below restarts the stream
    env.reset(seed=21)
    total = 0.0
    states = [env.unwrapped.state]
    for k in range(200):
        u = tr.per_joint("u")[k]
        _, r, term, trunc, info = env.step(u / env.unwrapped.u_max)
        total += r
        states.append(env.unwrapped.state)
        np.testing.assert_array_equal(info["u"], u)
    assert trunc and not term
    np.testing.assert_array_equal(np.array(states), tr.states[::10])
    assert -total == tr.cost


def test_default_torque_scale_is_the_power_of_two_above_the_box_corner():
    space = arm_default_space("pd-pd", 2)
    kp1 = np.array([space.bounds["kp1_j1"][1], space.bounds["kp1_j2"][1]])
    kp2 = np.array([space.bounds["kp2_j1"][1], space.bounds["kp2_j2"][1]])
    terms = arm_terms([0.0, 0.0], [0.0, 0.0], TWO)
    tau = terms.D @ (kp1 * np.array([1.0, 0.5])) + terms.g  # step from rest: v = kp1 e1
    u0 = kp2 * tau / np.asarray(TWO.K) + tau
    assert u0.max() == pytest.approx(1676.0, abs=1.0)
    assert 2.0 ** np.ceil(np.log2(u0.max())) == DEFAULT_ARM_U_MAX
    # and the box corner's first torque is what the simulator applies
    g = ArmGains(name="pd-pd", kp1=tuple(kp1), kd1=(0.0, 0.0), kp2=tuple(kp2), kd2=(0.0, 0.0))
    tr = simulate(g, plant=TWO, config=SimConfig(duration=0.05))
    np.testing.assert_allclose(tr.per_joint("u")[0], u0, rtol=1e-12)


def test_divergence_terminates_with_the_penalty():
    env = FlexibleJointArmEnv(divergence_penalty=7.0)
    env.reset(seed=0)
    term = False
    for _ in range(200):
        _, r, term, _, info = env.step(np.array([np.nan, 0.0]))
        if term:
            break
    assert term and info["diverged"] and r == pytest.approx(-1.5 - 7.0)
    with pytest.raises(ConfigError, match="reset"):
        env.step(np.zeros(2))


def test_reset_options_and_errors():
    env = FlexibleJointArmEnv()
    obs, _ = env.reset(options={"x0": [0.1] * 8, "reference": "sine"})
    assert obs[0] == np.float32(0.1) and env.reference[0].kind == "sine"
    obs, _ = env.reset()
    assert obs[0] == 0.0 and env.reference[0].kind == "step"
    with pytest.raises(ConfigError, match="unknown reset option"):
        env.reset(options={"seed": 1})
    with pytest.raises(ParameterError, match="3 links, but n = 2"):
        FlexibleJointArmEnv(n=2, plant=ArmParams.stack(*[ArmParams.from_single_link()] * 3))
    with pytest.raises(ParameterError, match="2 values"):
        env.step(np.zeros(3))
    with pytest.raises(ParameterError, match="exceeds torque_limit"):
        FlexibleJointArmEnv(u_max=300.0, torque_limit=200.0)
    assert FlexibleJointArmEnv(torque_limit=256.0).u_max == 256.0
    with pytest.raises(ConfigError, match="n must be a positive integer"):
        FlexibleJointArmEnv(n=0)
    assert FlexibleJointArmEnv(plant="two-link").plant == TWO == FlexibleJointArmEnv().plant


def test_render_draws_the_arm():
    env = FlexibleJointArmEnv(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (400, 400, 3) and frame.dtype == np.uint8 and frame.std() > 0
    env.close()
