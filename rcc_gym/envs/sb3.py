"""The batched env as a stable-baselines3 ``VecEnv``.

SB3 has its own vector API: ``step`` returns ``(obs, rewards, dones, infos)``
with one info dict per env, and an env that ends is reset at once, its last
observation stored in ``infos[i]["terminal_observation"]`` and
``infos[i]["TimeLimit.truncated"]`` telling a truncation from a termination
(:class:`~stable_baselines3.common.vec_env.DummyVecEnv` does the same per env).
:class:`SB3VecEnv` gives that API on top of a Gymnasium vector env in
``AutoresetMode.SAME_STEP``, whose ``final_obs``/``final_info`` carry exactly
what SB3 wants. :func:`make_sb3_vec_env` builds the batched
:class:`~rcc_gym.envs.vector.ArmReachVectorEnv` for it::

    from stable_baselines3 import PPO
    from rcc_gym.envs.sb3 import make_sb3_vec_env

    env = make_sb3_vec_env("RCC-7R-Reach-v0", num_envs=64, seed=0)  # in a VecMonitor
    PPO("MlpPolicy", env).learn(100_000)

Needs the ``train`` extra (stable-baselines3).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from stable_baselines3.common.vec_env import VecEnv, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

from rcc_gym.errors import InvalidConfigError

_FINAL_KEYS = ("final_obs", "final_info")


class SB3VecEnv(VecEnv):
    """A Gymnasium ``VectorEnv`` (``AutoresetMode.SAME_STEP``) seen as an SB3 ``VecEnv``.

    Seeds set with :meth:`seed` apply at the next :meth:`reset`, as in SB3.
    ``get_attr`` reads attributes of the vector env itself (shared by all
    envs); ``env_method`` is not supported (there are no per-env objects).

    Args:
        venv: the vector env; its ``metadata["autoreset_mode"]`` must be
            ``AutoresetMode.SAME_STEP``.
    """

    def __init__(self, venv: VectorEnv) -> None:
        mode = venv.metadata.get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            raise InvalidConfigError(
                f"venv must autoreset in AutoresetMode.SAME_STEP (SB3 resets at the step that ends), got {mode!r}"
            )
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> VecEnvObs:
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        options = [o for o in self._options if o]
        if options and (len(options) < self.num_envs or any(o is not options[0] for o in options)):
            raise InvalidConfigError("SB3VecEnv: reset options must be the same for every env (set_options(dict))")
        obs, info = self.venv.reset(seed=seeds, options=dict(options[0]) if options else None)
        self.reset_infos = unbatch_info(info, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        infos = unbatch_info(info, self.num_envs)
        if "final_info" in info:
            finals = unbatch_info(info["final_info"], self.num_envs)
            for i in np.flatnonzero(dones):
                self.reset_infos[i] = infos[i]
                infos[i] = finals[i]
                infos[i]["terminal_observation"] = info["final_obs"][i]
        for i, (term, trunc) in enumerate(zip(terminated.tolist(), truncated.tolist(), strict=True)):
            infos[i]["TimeLimit.truncated"] = trunc and not term
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames = self.venv.render()
        return list(frames) if frames is not None else [None] * self.num_envs

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self.venv, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if len(self._indices(indices)) != self.num_envs:
            raise NotImplementedError("SB3VecEnv: attributes are shared by all envs; set them for every env")
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **kwargs: Any) -> list:
        raise NotImplementedError("SB3VecEnv: the batched env has no per-env objects to call methods on")

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices) if isinstance(indices, Iterable) else [indices]


def unbatch_info(info: dict[str, Any], num_envs: int) -> list[dict[str, Any]]:
    """One dict per env from a Gymnasium batched info (``key`` arrays with ``_key`` masks).

    Values become Python scalars (``tolist``), as a single env reports them;
    an env gets a key only where its mask is True. ``final_obs``/``final_info``
    are left out (the caller handles them).
    """
    out: list[dict[str, Any]] = [{} for _ in range(num_envs)]
    for key, value in info.items():
        if key.startswith("_") or key in _FINAL_KEYS:
            continue
        mask = info.get(f"_{key}")
        envs = range(num_envs) if mask is None or mask.all() else np.flatnonzero(mask).tolist()
        if isinstance(value, dict):
            nested = unbatch_info(value, num_envs)
            for i in envs:
                out[i][key] = nested[i]
            continue
        values = value.tolist() if isinstance(value, np.ndarray) and value.dtype != object else list(value)
        for i in envs:
            out[i][key] = values[i]
    return out


def make_sb3_vec_env(
    env_id: str, num_envs: int, seed: int | None = None, monitor: bool = True, **kwargs: Any
) -> VecEnv:
    """The batched env of ``env_id`` (``gym.make_vec`` kwargs) as an SB3 ``VecEnv``, seeded if ``seed``.

    With ``monitor`` (default) it is wrapped in SB3's ``VecMonitor``, which
    records episode returns and lengths (SB3 does not add it to a ``VecEnv``).
    """
    venv = gym.make_vec(
        env_id, num_envs, vectorization_mode="vector_entry_point", autoreset_mode=AutoresetMode.SAME_STEP, **kwargs
    )
    env: VecEnv = SB3VecEnv(venv)
    if monitor:
        env = VecMonitor(env)
    if seed is not None:
        env.seed(seed)
    return env
