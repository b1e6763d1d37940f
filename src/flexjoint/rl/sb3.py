"""The native vector environment as a Stable-Baselines3 ``VecEnv`` (``pip install 'flexjoint[rl]'``).

:class:`SB3VecEnv` runs :class:`flexjoint.vector_env.FlexibleJointVectorEnv` in its
same-step autoreset mode, which is what Stable-Baselines3 expects of a ``VecEnv``: an
environment that ends is reset within the same :meth:`~SB3VecEnv.step_wait`, the
returned observation is the new episode's first, and its info holds
``"terminal_observation"`` (the last observation of the episode that ended) and
``"TimeLimit.truncated"`` (ended by the time limit, not by divergence). It gives the
same observations, rewards, dones and infos as SB3's ``DummyVecEnv`` over
``gymnasium.make("flexjoint/FlexibleJoint-v0", ...)`` for the same seeds
(``tests/test_rl.py``), and steps all environments in one compiled call.

Examples
--------
>>> from stable_baselines3 import PPO
>>> from flexjoint.rl.sb3 import SB3VecEnv
>>> env = SB3VecEnv(64, disturbance="uniform")
>>> model = PPO("MlpPolicy", env, n_steps=64, device="cpu")  # doctest: +SKIP
>>> model.learn(100_000)  # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError

try:
    from stable_baselines3.common.vec_env import VecEnv
    from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices
except ImportError as exc:  # pragma: no cover - exercised without the extra
    raise ModuleNotFoundError(
        "flexjoint.rl.sb3 needs Stable-Baselines3; install flexjoint[rl] (pip install 'flexjoint[rl]')",
        name=exc.name,
    ) from exc

from ..vector_env import FlexibleJointVectorEnv

__all__ = ["SB3VecEnv"]

_INFO_KEYS = ("t", "e1", "u", "diverged")


class SB3VecEnv(VecEnv):
    """Stable-Baselines3 ``VecEnv`` over :class:`~flexjoint.vector_env.FlexibleJointVectorEnv`.

    Parameters
    ----------
    num_envs : int
        Number of environments.
    **kwargs
        Every keyword of :class:`~flexjoint.vector_env.FlexibleJointVectorEnv` but
        ``autoreset_mode`` (always same-step here), e.g. ``disturbance="uniform"``,
        ``randomize=10``, ``max_episode_steps=200``.

    Notes
    -----
    Seeds and options follow SB3's conventions: :meth:`seed` (or ``model.set_random_seed``)
    and :meth:`set_options` apply at the next :meth:`reset`, environment ``i`` getting
    ``seed + i``. Rewards are float32 and ``infos`` a list of dicts holding ``"t"``,
    ``"e1"``, ``"u"`` and ``"diverged"`` of the episode's last step when it ends, as
    ``DummyVecEnv`` reports them. :meth:`get_attr` reads attributes of the native vector
    environment (the same value for every index).
    """

    def __init__(self, num_envs: int = 1, **kwargs: Any) -> None:
        if "autoreset_mode" in kwargs:
            raise ConfigError("SB3VecEnv always resets in the same step (SB3's convention); drop autoreset_mode")
        self.venv = FlexibleJointVectorEnv(num_envs, autoreset_mode="SameStep", **kwargs)
        self._actions: NDArray[Any] | None = None
        super().__init__(self.venv.num_envs, self.venv.single_observation_space, self.venv.single_action_space)

    # ------------------------------------------------------------------ VecEnv API
    def reset(self) -> NDArray[Any]:
        """Reset every environment (seeds and options of :meth:`seed` / :meth:`set_options`)."""
        n = self.num_envs
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        options = [dict(o) if o else {} for o in self._options]
        groups: list[tuple[dict[str, Any], NDArray[np.bool_]]] = []
        for i, opt in enumerate(options):
            for known, mask in groups:
                if known == opt:
                    mask[i] = True
                    break
            else:
                mask = np.zeros(n, dtype=np.bool_)
                mask[i] = True
                groups.append((opt, mask))
        obs: NDArray[Any] | None = None
        info: dict[str, Any] = {}
        for opt, mask in groups:
            call_opts = dict(opt) if mask.all() else {**opt, "reset_mask": mask}
            obs, part = self.venv.reset(seed=seeds, options=call_opts or None)
            for key in _INFO_KEYS:
                if key in info:
                    info[key] = np.where(mask, part[key], info[key])
                else:
                    info[key] = part[key]
        assert obs is not None
        self.reset_infos = self._info_list(info)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: NDArray[Any]) -> None:
        """Store the actions of the next :meth:`step_wait`."""
        self._actions = actions

    def step_wait(self) -> tuple[NDArray[Any], NDArray[np.float32], NDArray[np.bool_], list[dict[str, Any]]]:
        """Step every environment; ended ones are reset at once (SB3's convention)."""
        if self._actions is None:
            raise ConfigError("call step_async(actions) before step_wait()")
        actions, self._actions = self._actions, None
        obs, reward, terminated, truncated, info = self.venv.step(actions)
        dones = terminated | truncated
        infos = self._info_list(info)
        for entry in infos:
            entry["TimeLimit.truncated"] = False
        if dones.any():
            final = info["final_info"]
            final_obs = info["final_obs"]
            for i in np.flatnonzero(dones):
                entry = {key: final[key][i].item() for key in _INFO_KEYS}
                entry["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                entry["terminal_observation"] = final_obs[i]
                infos[i] = entry
                self.reset_infos[i] = {key: info[key][i].item() for key in _INFO_KEYS}
        return obs, reward.astype(np.float32), dones, infos

    def close(self) -> None:
        """Close the native vector environment."""
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The native vector environment's attribute, once per index."""
        value = getattr(self.venv, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the native vector environment (all environments at once)."""
        if len(list(self._get_indices(indices))) != self.num_envs:
            raise ConfigError("the environments share their attributes; set them for all indices at once")
        setattr(self.venv, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        """Call a method of the native vector environment once; its result for every index."""
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """No environment is wrapped in a Gymnasium wrapper."""
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[NDArray[np.uint8] | None]:
        """One RGB frame per environment (``render_mode="rgb_array"``)."""
        frames = self.venv.render()
        return [None] * self.num_envs if frames is None else list(frames)

    # ------------------------------------------------------------------ helpers
    def _info_list(self, info: dict[str, Any]) -> list[dict[str, Any]]:
        columns = [info[key].tolist() for key in _INFO_KEYS]
        return [dict(zip(_INFO_KEYS, row, strict=True)) for row in zip(*columns, strict=True)]
