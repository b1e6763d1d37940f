"""A trained policy as a controller family of the batch kernel (controller ``learned``).

The actor of an :class:`~flexjoint.rl.policy.MLPPolicy` is packed into one parameter
vector and evaluated by a compiled law at every control instant, so a learned controller
meets exactly what every other controller meets in the kernel: the real-machine scenarios
(sensor noise, quantization, delay, saturation, plant spread), the same episodes and the
same cost ``J``. The law builds the environment's observation ``[x1, x2, x3, x4, x1d,
x1d']`` from the *measured* state, rounds it to float32 as the environment does by default,
applies the policy's ``VecNormalize`` statistics, runs the dense layers in float64 and maps
the action ``a ∈ [-1, 1]`` (rounded to float32, as the policy returns it) to the torque
``u_max · a``.

Packed layout (``LEARNED_HEADER`` first)::

    [n_layers, activation (0 tanh, 1 relu), squash, normalized, obs_clip, obs_epsilon, u_max,
     obs_mean (6), obs_var (6),
     then per layer: n_in, n_out, W (n_in · n_out, row-major), b (n_out)]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..families import ControllerFamily, register_controller_family
from .policy import ACTIVATIONS, MLPPolicy, load_policy

__all__ = ["LEARNED", "LEARNED_HEADER", "MAX_WIDTH", "LearnedSpec", "pack_policy", "unpack_policy"]

#: Names of the fixed head of the packed vector (then mean and variance, then the layers).
LEARNED_HEADER: tuple[str, ...] = ("n_layers", "activation", "squash", "normalized", "obs_clip", "obs_epsilon",
                                   "u_max")
_HEAD = len(LEARNED_HEADER) + 12
#: Widest layer the compiled law evaluates.
MAX_WIDTH = 256


def pack_policy(policy: MLPPolicy, u_max: float) -> NDArray[np.float64]:
    """The packed parameter vector of ``policy`` with torque scale ``u_max`` (N·m)."""
    if not (math.isfinite(u_max) and u_max > 0):
        raise ConfigError(f"u_max must be a positive number of N·m, got {u_max!r}")
    widths = [w.shape[1] for w in policy.weights]
    if max(widths) > MAX_WIDTH:
        raise ConfigError(f"the compiled learned law evaluates layers up to {MAX_WIDTH} wide, got {max(widths)}")
    normalized = policy.obs_mean is not None
    head = [len(policy.weights), ACTIVATIONS.index(policy.activation), float(policy.squash), float(normalized),
            policy.obs_clip, policy.obs_epsilon, float(u_max)]
    mean = policy.obs_mean if policy.obs_mean is not None else np.zeros(6)
    var = policy.obs_var if policy.obs_var is not None else np.ones(6)
    parts: list[NDArray[np.float64]] = [np.array(head, dtype=np.float64), np.asarray(mean, float),
                                        np.asarray(var, float)]
    for w, b in zip(policy.weights, policy.biases, strict=True):
        parts += [np.array([w.shape[0], w.shape[1]], dtype=np.float64), w.astype(np.float64).ravel(),
                  b.astype(np.float64)]
    return np.concatenate(parts)


def unpack_policy(row: NDArray[np.float64]) -> tuple[MLPPolicy, float]:
    """The policy and torque scale of a packed vector (the inverse of :func:`pack_policy`)."""
    v = np.asarray(row, dtype=np.float64)
    n = int(v[0])
    weights, biases = [], []
    off = _HEAD
    for _ in range(n):
        n_in, n_out = int(v[off]), int(v[off + 1])
        off += 2
        weights.append(v[off:off + n_in * n_out].reshape(n_in, n_out).astype(np.float32))
        off += n_in * n_out
        biases.append(v[off:off + n_out].astype(np.float32))
        off += n_out
    normalized = v[3] != 0.0
    policy = MLPPolicy(weights=tuple(weights), biases=tuple(biases), activation=ACTIVATIONS[int(v[1])],
                       squash=bool(v[2]), obs_mean=v[7:13].copy() if normalized else None,
                       obs_var=v[13:19].copy() if normalized else None, obs_clip=float(v[4]),
                       obs_epsilon=float(v[5]))
    return policy, float(v[6])


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def learned_law(
    variant: int, xm: NDArray[np.float64], r: NDArray[np.float64], params: NDArray[np.float64],
    model: NDArray[np.float64], aux: NDArray[np.float64], work: NDArray[np.float64],
    u: NDArray[np.float64], sig: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled
    """The packed policy's torque at one control instant (the kernel's law interface)."""
    n_layers = int(params[0])
    relu = params[1] != 0.0
    squash = params[2] != 0.0
    normalized = params[3] != 0.0
    clip = params[4]
    eps = params[5]
    u_max = params[6]
    z = work[0:MAX_WIDTH]
    z2 = work[MAX_WIDTH:2 * MAX_WIDTH]
    for i in range(6):
        raw = xm[i] if i < 4 else r[0, i - 4]
        v = float(np.float32(raw))  # the environment's float32 observation
        if normalized:
            v = (v - params[7 + i]) / math.sqrt(params[13 + i] + eps)
            v = min(max(v, -clip), clip)
        z[i] = v
    off = 19
    for k in range(n_layers):
        n_in = int(params[off])
        n_out = int(params[off + 1])
        off += 2
        # row by row of the weight matrix (contiguous, vectorizable); each output still sums
        # its inputs in order i = 0, 1, … and adds the bias last
        for j in range(n_out):
            z2[j] = 0.0
        for i in range(n_in):
            zi = z[i]
            row = off + i * n_out
            for j in range(n_out):
                z2[j] += zi * params[row + j]
        for j in range(n_out):
            acc = z2[j] + params[off + n_in * n_out + j]
            if k < n_layers - 1:
                acc = max(acc, 0.0) if relu else math.tanh(acc)
            z2[j] = acc
        off += n_in * n_out + n_out
        for j in range(n_out):
            z[j] = z2[j]
    a = math.tanh(z[0]) if squash else min(max(z[0], -1.0), 1.0)
    u[0] = u_max * float(np.float32(a))


@dataclass(frozen=True, eq=False)
class LearnedSpec:
    """A trained policy as a controller (``name = "learned"``).

    Attributes
    ----------
    policy : MLPPolicy
        The actor network.
    u_max : float
        Torque of the action ``a = 1``, N·m (the environment's scale it was trained with).
    """

    policy: MLPPolicy
    u_max: float
    name: str = field(default="learned", init=False)

    @classmethod
    def packaged(cls) -> LearnedSpec:
        """The policy shipped with flexjoint (trained by ``benchmarks/bench_rl.py``)."""
        policy = load_policy()
        return cls(policy, float(policy.metadata.get("env", {}).get("u_max", 512.0)))

    def flat(self) -> dict[str, Any]:
        """A short description (the weights are not listed)."""
        return {"parameters": self.policy.n_parameters, "u_max": self.u_max,
                "algorithm": self.policy.metadata.get("algorithm")}

    def to_mapping(self) -> dict[str, Any]:
        """What a report or ``run.json`` shows of the controller."""
        return self.flat()


def _unpack(name: str, row: NDArray[np.float64]) -> LearnedSpec:
    policy, u_max = unpack_policy(row)
    return LearnedSpec(policy, u_max)


def _default(name: str) -> LearnedSpec:
    return LearnedSpec.packaged()


#: The learned controller family: one controller, ``learned``; parameters are the packed
#: network (variable length), so it has no tuning box — it is trained, not tuned.
LEARNED = register_controller_family(ControllerFamily(
    name="learned", controllers=("learned",), param_names=(), signal_names=(), law=learned_law,
    work_size=2 * MAX_WIDTH, pack=lambda spec: pack_policy(spec.policy, spec.u_max), unpack=_unpack,
    default_spec=_default,
))
