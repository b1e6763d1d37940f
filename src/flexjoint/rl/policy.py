"""A trained actor network as plain NumPy: save, load and run it without PyTorch.

:class:`MLPPolicy` holds the deterministic actor of a Stable-Baselines3 model (PPO/A2C's
Gaussian mean, or SAC's tanh-squashed mean): dense layers, one activation between them,
and optionally the observation normalization of ``VecNormalize``. Its file is a
compressed ``.npz`` read with ``allow_pickle=False`` (no code runs when loading).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError, ParameterError

__all__ = ["ACTIVATIONS", "LEARNED_POLICY", "MLPPolicy", "load_policy"]

#: Hidden-layer activations an :class:`MLPPolicy` may use.
ACTIVATIONS: tuple[str, ...] = ("tanh", "relu")
#: File format version written by :meth:`MLPPolicy.save`.
FORMAT_VERSION = 1
#: The packaged learned policy (trained by ``benchmarks/bench_rl.py``), inside the package.
LEARNED_POLICY = "data/learned_ppo.npz"


def _activate(name: str, z: NDArray[np.float64]) -> NDArray[np.float64]:
    if name == "tanh":
        return np.tanh(z)
    return np.maximum(z, 0.0)


@dataclass(frozen=True, eq=False)
class MLPPolicy:
    """Deterministic actor ``a = f(obs)``: dense layers with one hidden activation.

    Parameters
    ----------
    weights : sequence of ndarray
        Layer ``k`` maps ``z ↦ z @ weights[k] + biases[k]``; ``weights[k]`` has shape
        ``(inputs, outputs)``, the first takes the 6 observation entries, the last gives 1.
    biases : sequence of ndarray
        One per layer, shape ``(outputs,)``.
    activation : {"tanh", "relu"}
        Applied after every layer but the last.
    squash : bool
        Apply ``tanh`` to the output (SAC's squashed Gaussian); otherwise the output is
        clipped to ``[-1, 1]`` (PPO's Gaussian mean, as SB3's ``predict`` clips it).
    obs_mean, obs_var : ndarray, optional
        ``VecNormalize`` statistics: observations enter as
        ``clip((obs - mean) / sqrt(var + obs_epsilon), -obs_clip, obs_clip)``.
    obs_clip, obs_epsilon : float
        ``VecNormalize``'s ``clip_obs`` and ``epsilon``.
    metadata : mapping
        JSON-serializable facts about the policy (algorithm, environment keywords,
        training budget and time); saved with it.

    Notes
    -----
    The forward pass runs in float64 from the stored float32 weights; it equals SB3's
    float32 ``predict(obs, deterministic=True)`` to float32 rounding (``tests/test_rl.py``).
    """

    weights: tuple[NDArray[np.float32], ...]
    biases: tuple[NDArray[np.float32], ...]
    activation: str = "tanh"
    squash: bool = False
    obs_mean: NDArray[np.float64] | None = None
    obs_var: NDArray[np.float64] | None = None
    obs_clip: float = 10.0
    obs_epsilon: float = 1e-8
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        weights = tuple(np.array(w, dtype=np.float32) for w in self.weights)
        biases = tuple(np.array(b, dtype=np.float32) for b in self.biases)
        if not weights or len(weights) != len(biases):
            raise ParameterError("a policy needs one bias per weight matrix and at least one layer")
        width = 6
        for k, (w, b) in enumerate(zip(weights, biases, strict=True)):
            if w.ndim != 2 or w.shape[0] != width or b.shape != (w.shape[1],):
                raise ParameterError(
                    f"policy layer {k}: weights {w.shape} and bias {b.shape} do not take {width} inputs"
                )
            if not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
                raise ParameterError(f"policy layer {k} holds non-finite weights")
            width = w.shape[1]
        if width != 1:
            raise ParameterError(f"the last policy layer must give 1 output (the action), got {width}")
        if self.activation not in ACTIVATIONS:
            raise ConfigError(f"unknown activation {self.activation!r}; choose one of {', '.join(ACTIVATIONS)}")
        if (self.obs_mean is None) != (self.obs_var is None):
            raise ParameterError("give both obs_mean and obs_var, or neither")
        mean = var = None
        if self.obs_mean is not None and self.obs_var is not None:
            mean = np.array(self.obs_mean, dtype=np.float64)
            var = np.array(self.obs_var, dtype=np.float64)
            if mean.shape != (6,) or var.shape != (6,) or not np.all(np.isfinite(mean)) \
                    or not np.all(np.isfinite(var)) or np.any(var < 0):
                raise ParameterError("obs_mean and obs_var must be 6 finite numbers (var >= 0)")
        if not (np.isfinite(self.obs_clip) and self.obs_clip > 0 and np.isfinite(self.obs_epsilon)
                and self.obs_epsilon > 0):
            raise ParameterError("obs_clip and obs_epsilon must be positive and finite")
        try:
            metadata = json.loads(json.dumps(dict(self.metadata), allow_nan=False))
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"policy metadata must be JSON-serializable: {exc}") from None
        object.__setattr__(self, "weights", weights)
        object.__setattr__(self, "biases", biases)
        object.__setattr__(self, "obs_mean", mean)
        object.__setattr__(self, "obs_var", var)
        object.__setattr__(self, "obs_clip", float(self.obs_clip))
        object.__setattr__(self, "obs_epsilon", float(self.obs_epsilon))
        object.__setattr__(self, "squash", bool(self.squash))
        object.__setattr__(self, "metadata", metadata)

    # ------------------------------------------------------------------ running
    @property
    def n_parameters(self) -> int:
        """Number of weights and biases."""
        return int(sum(w.size + b.size for w, b in zip(self.weights, self.biases, strict=True)))

    def __call__(self, obs: ArrayLike) -> NDArray[np.float32]:
        """Actions for a batch of observations.

        Parameters
        ----------
        obs : array_like, shape (B, 6) or (6,)
            Observations ``[x1, x2, x3, x4, x1d, x1d_dot]``.

        Returns
        -------
        ndarray of float32, shape (B, 1) (or (1,) for one observation)
            Normalized torques in ``[-1, 1]``.
        """
        z = np.asarray(obs, dtype=np.float64)
        single = z.ndim == 1
        z = np.atleast_2d(z)
        if z.shape[-1] != 6 or z.ndim != 2:
            raise ParameterError(f"observations must have shape (B, 6), got {np.shape(obs)}")
        if self.obs_mean is not None and self.obs_var is not None:
            z = np.clip((z - self.obs_mean) / np.sqrt(self.obs_var + self.obs_epsilon),
                        -self.obs_clip, self.obs_clip)
        last = len(self.weights) - 1
        for k, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            z = z @ w.astype(np.float64) + b.astype(np.float64)
            if k < last:
                z = _activate(self.activation, z)
        z = np.tanh(z) if self.squash else np.clip(z, -1.0, 1.0)
        out = z.astype(np.float32)
        return out[0] if single else out

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path) -> Path:
        """Write the policy to ``path`` (compressed ``.npz``; no pickles)."""
        path = Path(path)
        arrays: dict[str, Any] = {
            "format": np.array(FORMAT_VERSION), "activation": np.array(self.activation),
            "squash": np.array(self.squash), "obs_clip": np.array(self.obs_clip),
            "obs_epsilon": np.array(self.obs_epsilon),
            "metadata": np.array(json.dumps(self.metadata, sort_keys=True)),
        }
        for k, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            arrays[f"w{k}"] = w
            arrays[f"b{k}"] = b
        if self.obs_mean is not None and self.obs_var is not None:
            arrays["obs_mean"] = self.obs_mean
            arrays["obs_var"] = self.obs_var
        try:
            with path.open("wb") as fh:
                np.savez_compressed(fh, **arrays)
        except OSError as exc:
            raise ConfigError(f"cannot write policy file {str(path)!r}: {exc.strerror or exc}") from None
        return path

    @classmethod
    def load(cls, path: str | Path) -> MLPPolicy:
        """Read a policy written by :meth:`save`.

        Raises
        ------
        ConfigError
            If the file is missing, not a policy file or of another format version.
        """
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                files = dict(data.items())
        except FileNotFoundError:
            raise ConfigError(f"policy file {str(path)!r} not found") from None
        except (OSError, ValueError) as exc:
            raise ConfigError(f"cannot read policy file {str(path)!r}: {exc}") from None
        return cls._from_arrays(files, str(path))

    @classmethod
    def _from_arrays(cls, files: Mapping[str, NDArray[Any]], where: str) -> MLPPolicy:
        required = {"format", "activation", "squash", "obs_clip", "obs_epsilon", "metadata", "w0", "b0"}
        missing = sorted(required - set(files))
        if missing:
            raise ConfigError(f"{where} is not a flexjoint policy file (missing {', '.join(missing)})")
        if int(files["format"]) != FORMAT_VERSION:
            raise ConfigError(
                f"{where} has policy format {int(files['format'])}; this flexjoint reads format {FORMAT_VERSION}"
            )
        n_layers = sum(1 for key in files if key.startswith("w") and key[1:].isdigit())
        try:
            return cls(
                weights=tuple(files[f"w{k}"] for k in range(n_layers)),
                biases=tuple(files[f"b{k}"] for k in range(n_layers)),
                activation=str(files["activation"]), squash=bool(files["squash"]),
                obs_mean=files.get("obs_mean"), obs_var=files.get("obs_var"),
                obs_clip=float(files["obs_clip"]), obs_epsilon=float(files["obs_epsilon"]),
                metadata=json.loads(str(files["metadata"])),
            )
        except (KeyError, ValueError) as exc:
            raise ConfigError(f"{where} is not a valid flexjoint policy file: {exc}") from None

    # ------------------------------------------------------------------ from Stable-Baselines3
    @classmethod
    def from_sb3(
        cls, model: Any, vec_normalize: Any = None, metadata: Mapping[str, Any] | None = None
    ) -> MLPPolicy:
        """The deterministic actor of a Stable-Baselines3 model.

        Parameters
        ----------
        model : stable_baselines3 PPO, A2C or SAC
            With the default ``MlpPolicy`` (flatten features, one activation type).
        vec_normalize : stable_baselines3 VecNormalize, optional
            The wrapper it was trained in, whose observation statistics are kept.
        metadata : mapping, optional
            Facts to store with the policy.

        Raises
        ------
        ConfigError
            For a policy this class cannot represent (images, dict observations, custom
            feature extractors, mixed activations, another action size).
        """
        import torch.nn as nn
        from stable_baselines3.common.torch_layers import FlattenExtractor

        policy = model.policy
        if hasattr(policy, "actor") and hasattr(policy.actor, "mu"):  # SAC / TD3-style actor
            actor = policy.actor
            if not hasattr(actor, "log_std"):
                raise ConfigError("only SAC's squashed-Gaussian actor is supported among off-policy actors")
            extractor, body, head, squash = actor.features_extractor, actor.latent_pi, actor.mu, True
        elif hasattr(policy, "mlp_extractor") and hasattr(policy, "action_net"):  # PPO / A2C
            extractor, body, head = policy.pi_features_extractor, policy.mlp_extractor.policy_net, policy.action_net
            squash = bool(policy.squash_output)
        else:
            raise ConfigError(f"cannot export a policy of type {type(policy).__name__}")
        if not isinstance(extractor, FlattenExtractor):
            raise ConfigError("only the default flatten feature extractor can be exported")
        layers = [m for m in body if isinstance(m, nn.Linear)] + [head]
        acts = {type(m).__name__ for m in body if not isinstance(m, nn.Linear)}
        names = {"Tanh": "tanh", "ReLU": "relu"}
        if len(acts) > 1 or not acts.issubset(names):
            raise ConfigError(f"hidden activations {sorted(acts)} cannot be exported; use Tanh or ReLU")
        activation = names[acts.pop()] if acts else "tanh"
        kwargs: dict[str, Any] = {}
        if vec_normalize is not None:
            if not getattr(vec_normalize, "norm_obs", False):
                raise ConfigError("the VecNormalize given does not normalize observations")
            kwargs = {"obs_mean": vec_normalize.obs_rms.mean, "obs_var": vec_normalize.obs_rms.var,
                      "obs_clip": vec_normalize.clip_obs, "obs_epsilon": vec_normalize.epsilon}
        return cls(
            weights=tuple(m.weight.detach().cpu().numpy().T.copy() for m in layers),
            biases=tuple(m.bias.detach().cpu().numpy().copy() for m in layers),
            activation=activation, squash=squash, metadata=dict(metadata or {}), **kwargs,
        )


def load_policy(path: str | Path | None = None) -> MLPPolicy:
    """Load a policy file, or the packaged :data:`LEARNED_POLICY` when ``path`` is ``None``."""
    if path is not None:
        return MLPPolicy.load(path)
    resource = resources.files("flexjoint").joinpath(LEARNED_POLICY)
    with resources.as_file(resource) as file:
        return MLPPolicy.load(file)
