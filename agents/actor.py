"""A trained agent's deterministic action as plain arrays: the policy network without torch.

An SB3 policy network of linear layers and element-wise activations (the MlpPolicy of PPO, A2C, SAC and TD3) acts
deterministically as ``post(f_L(W_L ... f_1(W_1 x + b_1) ... + b_L))``, where ``post`` clips the action to the
action space or, for squashed policies (SAC, TD3), maps the tanh output onto it. :class:`MLPActor` holds those
weights in float64 and computes that map in a numba kernel with a fixed order of operations, so that

* acting needs neither torch nor SB3 (``uwmanip compare`` never imports them: about a second per process), and
* each row's action is bitwise independent of the batch it is computed in (a BLAS matrix product is not: its
  kernels for small and large batches round differently), so a batched evaluation equals the per-episode one.
  The products are a small numba kernel with one fixed order of additions; the activations are numpy's.

The actor is written next to ``model.zip`` as ``actor.npz`` (:data:`ACTOR_FILE`) with the SHA-256 of the model
file it was taken from; a stale file (model.zip replaced) is never used. :meth:`MLPActor.from_sb3` refuses
(returns None) any network it cannot reproduce to 1e-12 of SB3's own float64 forward pass, which it checks on
random inputs; such an agent acts through torch as before.
"""

from __future__ import annotations

import hashlib
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from uwmanip_gym import portable as pm

__all__ = ["ACTIVATIONS", "ACTOR_FILE", "MLPActor", "double_precision", "file_sha256"]

ACTOR_FILE = "actor.npz"
FORMAT = 1
ACTIVATIONS = ("identity", "tanh", "relu")
_TORCH_ACTIVATIONS = {"Identity": "identity", "Tanh": "tanh", "ReLU": "relu"}
_AGREEMENT = 1e-12                               # max |numpy - torch| of an action in [-1, 1] to accept the copy


def file_sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _to_double(module, inputs):
    return tuple(x.double() for x in inputs)


def double_precision(policy):
    """A float64 copy of an SB3 policy, in evaluation mode (imports torch). SB3 casts observations to float32
    before the features extractor; a hook on every extractor casts them back (exactly: they are float32 values)."""
    import torch as th
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    # rebuilt from its constructor and weights, as SB3's own BasePolicy.load does (a deepcopy fails right after
    # training: the policy then holds non-leaf tensors of its last action distribution)
    with th.random.fork_rng(devices=[]):          # the constructor draws initial weights: leave the user's
        policy64 = type(policy)(**policy._get_constructor_parameters())   # torch generator where it was
    policy64.load_state_dict(policy.state_dict())
    policy64 = policy64.double()
    for module in policy64.modules():
        if isinstance(module, BaseFeaturesExtractor):
            module.register_forward_pre_hook(_to_double)
    policy64.set_training_mode(False)
    return policy64


def _affine(x, WT, b):
    """x (n, in) @ WT (in, out) + b with one fixed order of operations for every element: out[i, j] is b[j]
    plus the products x[i, k] WT[k, j] added for k = 0, 1, ... in turn, whatever n (the loop over j vectorises
    without reordering any sum)."""
    n, n_in = x.shape
    out = np.empty((n, WT.shape[1]))
    for i in range(n):
        out[i, :] = b
    for k in range(n_in):
        w = WT[k]
        for i in range(n):
            xk = x[i, k]
            o = out[i]
            for j in range(w.shape[0]):
                o[j] += w[j] * xk
    return out


try:                                    # numba caches next to the source or where uwmanip_gym told it to
    _affine_kernel = njit(cache=True)(_affine)
except RuntimeError:                    # no writable cache folder at all: compile in every process
    _affine_kernel = njit(_affine)


def _activate(z: np.ndarray, kind: str) -> np.ndarray:
    """The activation in place: tanh from :mod:`uwmanip_gym.portable`, which gives each element the same bits on
    every CPU and wherever it sits in the array (numpy's tanh has AVX2 and AVX-512 loops that round differently,
    and a SIMD loop's tail is computed apart from its body)."""
    if kind == "tanh":
        z[...] = pm.tanh_array(z)
    elif kind == "relu":
        np.maximum(z, 0.0, out=z)
    return z


@dataclass(frozen=True, eq=False)
class MLPActor:
    """A deterministic policy network: ``layers`` of (W (out, in), b (out,)) in float64, the activation after
    each layer (``ACTIVATIONS``), and the action map: ``squash`` False clips to [low, high]; True maps the
    network's tanh output u onto the box as SB3's ``unscale_action`` does, low + (u + 1) (high - low) / 2.

    Attributes:
        obs_low, obs_high: the observation space the network was trained on (float32 arrays).
        action_low, action_high: the action space (float32 arrays).
        source_sha256: the SHA-256 of the model.zip the weights came from ("" if unknown).
    """

    layers: tuple[tuple[np.ndarray, np.ndarray], ...]
    activations: tuple[str, ...]
    squash: bool
    obs_low: np.ndarray
    obs_high: np.ndarray
    action_low: np.ndarray
    action_high: np.ndarray
    source_sha256: str = ""

    batched = True

    def __post_init__(self):
        if not self.layers or len(self.activations) != len(self.layers):
            raise ValueError(f"an actor needs one activation per layer; got {len(self.layers)} layers and "
                             f"{len(self.activations)} activations")
        unknown = set(self.activations) - set(ACTIVATIONS)
        if unknown:
            raise ValueError(f"unknown activations {sorted(unknown)}; known: {list(ACTIVATIONS)}")
        sizes = [self.layers[0][0].shape[1]]
        for W, b in self.layers:
            if W.ndim != 2 or b.shape != (W.shape[0],) or W.shape[1] != sizes[-1]:
                raise ValueError(f"layer shapes do not chain: W {W.shape}, b {b.shape} after a layer of {sizes[-1]}")
            if not (np.all(np.isfinite(W)) and np.all(np.isfinite(b))):
                raise ValueError("an actor's weights must be finite")
            sizes.append(W.shape[0])
        if self.obs_low.shape != (sizes[0],) or self.action_low.shape != (sizes[-1],) \
                or self.obs_high.shape != self.obs_low.shape or self.action_high.shape != self.action_low.shape:
            raise ValueError(f"spaces {self.obs_low.shape} -> {self.action_low.shape} do not fit a network "
                             f"{sizes[0]} -> {sizes[-1]}")
        # the action is clipped to (or, squashed, mapped onto) these bounds: infinite or reversed ones give NaN
        if not (np.all(np.isfinite(self.action_low)) and np.all(np.isfinite(self.action_high))
                and np.all(self.action_low < self.action_high)):
            raise ValueError("an actor's action bounds must be finite with low < high")
        # the kernel's layout: W transposed to (in, out), row-major
        object.__setattr__(self, "_kernel_layers", tuple((np.ascontiguousarray(W.T, dtype=np.float64),
                                                           np.ascontiguousarray(b, dtype=np.float64))
                                                          for W, b in self.layers))

    @property
    def obs_size(self) -> int:
        return int(self.layers[0][0].shape[1])

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """The actions (float64) of network inputs x, (obs_size,) or (n, obs_size). The inputs are taken as SB3
        takes them: rounded to float32 first."""
        x = np.asarray(x)
        rows = np.ascontiguousarray(np.atleast_2d(x), dtype=np.float32).astype(np.float64)
        if rows.ndim != 2 or rows.shape[1] != self.obs_size:
            raise ValueError(f"the actor takes inputs of shape ({self.obs_size},) or (n, {self.obs_size}); got "
                             f"{x.shape}")
        u = rows
        for (WT, b), kind in zip(self._kernel_layers, self.activations):
            u = _activate(_affine_kernel(u, WT, b), kind)
        if self.squash:
            low, high = self.action_low, self.action_high
            a = low + (0.5 * (u + 1.0) * (high - low))
        else:
            a = np.clip(u, self.action_low, self.action_high)
        return a[0] if x.ndim == 1 else a

    # ---- persistence ------------------------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        from uwmanip_gym.atomic import atomic_open

        arrays = {"format": np.asarray(FORMAT), "activations": np.asarray(self.activations),
                  "squash": np.asarray(self.squash), "obs_low": self.obs_low, "obs_high": self.obs_high,
                  "action_low": self.action_low, "action_high": self.action_high,
                  "source_sha256": np.asarray(self.source_sha256)}
        for i, (W, b) in enumerate(self.layers):
            arrays[f"W{i}"], arrays[f"b{i}"] = _compact(W), _compact(b)
        with atomic_open(path, "wb") as f:
            np.savez(f, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> "MLPActor":
        """The actor in an actor.npz (read without pickles); ValueError saying why if it is not a readable one of
        this format, each array checked for its kind and shape."""
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except (OSError, EOFError, ValueError, zipfile.BadZipFile) as err:
            raise ValueError(f"{path} is not a readable actor file: {err}") from err
        try:
            if _scalar(arrays, "format", np.integer) != FORMAT:
                raise ValueError(f"not of format {FORMAT}")
            activations = _array(arrays, "activations", np.str_, ndim=1)
            n = len(activations)
            return cls(layers=tuple((_array(arrays, f"W{i}", np.floating, ndim=2).astype(np.float64),
                                     _array(arrays, f"b{i}", np.floating, ndim=1).astype(np.float64))
                                    for i in range(n)),
                       activations=tuple(str(a) for a in activations),
                       squash=bool(_scalar(arrays, "squash", np.bool_)),
                       obs_low=_array(arrays, "obs_low", np.floating, ndim=1),
                       obs_high=_array(arrays, "obs_high", np.floating, ndim=1),
                       action_low=_array(arrays, "action_low", np.floating, ndim=1),
                       action_high=_array(arrays, "action_high", np.floating, ndim=1),
                       source_sha256=str(_scalar(arrays, "source_sha256", np.str_)))
        except ValueError as err:
            raise ValueError(f"{path} is not a readable actor file: {err}") from None

    # ---- from an SB3 policy -----------------------------------------------------------------------------------
    @classmethod
    def from_sb3(cls, policy, source_sha256: str = "") -> "MLPActor | None":
        """The actor of an SB3 policy (ActorCriticPolicy of PPO/A2C, SAC's or TD3's policy) if its deterministic
        action is an MLP of Linear and Tanh/ReLU/Identity layers on flattened observations and the copy agrees
        with SB3's float64 forward pass to 1e-12 on random inputs; else None (the agent then acts through torch).
        """
        try:
            actor = cls._extract(policy, source_sha256)
        except _Unsupported:
            return None
        return actor if actor._agrees_with(policy) else None

    @classmethod
    def _extract(cls, policy, source_sha256: str) -> "MLPActor":
        from stable_baselines3.common.policies import ActorCriticPolicy
        from stable_baselines3.common.torch_layers import FlattenExtractor

        space, act_space = policy.observation_space, policy.action_space
        if getattr(space, "shape", None) is None or len(space.shape) != 1 or not hasattr(act_space, "low") \
                or len(act_space.shape) != 1 or not np.all(np.isfinite(act_space.low)) \
                or not np.all(np.isfinite(act_space.high)):
            raise _Unsupported
        if isinstance(policy, ActorCriticPolicy):
            extractor = policy.pi_features_extractor
            modules = list(policy.mlp_extractor.policy_net) + [policy.action_net]
            squash = bool(policy.squash_output)
            if policy.use_sde and squash:
                raise _Unsupported
        elif hasattr(policy, "actor") and hasattr(policy.actor, "mu"):
            actor = policy.actor
            extractor = actor.features_extractor
            if hasattr(actor, "latent_pi"):                        # SAC: tanh(mu(latent_pi(x)))
                if getattr(actor, "use_sde", False):
                    raise _Unsupported
                modules = list(actor.latent_pi) + [actor.mu, "tanh"]
            else:                                                  # TD3: mu ends with its own Tanh
                modules = list(actor.mu)
            squash = True
        else:
            raise _Unsupported
        if type(extractor) is not FlattenExtractor:
            raise _Unsupported
        return cls(*_layers(modules), squash=squash, obs_low=np.asarray(space.low, np.float32),
                   obs_high=np.asarray(space.high, np.float32), action_low=np.asarray(act_space.low, np.float32),
                   action_high=np.asarray(act_space.high, np.float32), source_sha256=source_sha256)

    def _agrees_with(self, policy) -> bool:
        import torch as th

        net = double_precision(policy)
        rng = np.random.default_rng(0)
        x = rng.uniform(-3.0, 3.0, size=(64, self.obs_size)).astype(np.float32)
        with th.no_grad():
            ref = net._predict(th.as_tensor(x), deterministic=True).numpy()
        ref = net.unscale_action(ref) if net.squash_output else np.clip(ref, net.action_space.low,
                                                                         net.action_space.high)
        ours = self(x)
        return ours.shape == ref.shape and bool(np.max(np.abs(ours - ref)) <= _AGREEMENT)


def _array(arrays: dict, name: str, kind, ndim: int) -> np.ndarray:
    """arrays[name] if it is an array of that kind (np.floating, np.str_, ...) and number of dimensions."""
    if name not in arrays:
        raise ValueError(f"no array {name!r}")
    a = arrays[name]
    if a.ndim != ndim or not np.issubdtype(a.dtype, kind):
        raise ValueError(f"array {name!r} must be {ndim}-D of {kind.__name__}, got {a.dtype} of shape {a.shape}")
    return a


def _scalar(arrays: dict, name: str, kind):
    return _array(arrays, name, kind, ndim=0)[()]


def _compact(x: np.ndarray) -> np.ndarray:
    """float32 if that holds x exactly (SB3's weights are float32), else float64."""
    x32 = x.astype(np.float32)
    return x32 if np.array_equal(x32.astype(np.float64), x) else x


class _Unsupported(Exception):
    """The network is not a plain MLP this module reproduces."""


def _layers(modules) -> tuple[tuple, tuple]:
    """(layers, activations) from a sequence of torch Linear and activation modules (or the string "tanh")."""
    from torch import nn

    layers: list[tuple[np.ndarray, np.ndarray]] = []
    activations: list[str] = []
    for m in modules:
        if isinstance(m, nn.Linear):
            if m.bias is None:
                raise _Unsupported
            layers.append((m.weight.detach().cpu().double().numpy().copy(),
                           m.bias.detach().cpu().double().numpy().copy()))
            activations.append("identity")
        else:
            kind = m if isinstance(m, str) else _TORCH_ACTIVATIONS.get(type(m).__name__)
            if kind is None or not layers or activations[-1] != "identity":
                raise _Unsupported                                # an unknown module, or two activations in a row
            activations[-1] = kind
    if not layers:
        raise _Unsupported
    return tuple(layers), tuple(activations)
