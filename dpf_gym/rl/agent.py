"""``RLAgent``, the ``rl`` agent: a policy trained by ``dpf-gym train`` (stable-baselines3 PPO or SAC).

``make_agent("rl", observation_space, action_space, env_id=ID)`` loads the policy shipped
for ``ID`` in ``dpf_gym/policies/``: the one specialised for that id if there is one, else
the shipped general policy (``general=True`` picks the general one anyway);
``model_path=PATH`` loads another (a model zip written
by ``dpf-gym train``, with its ``config.json`` beside it). The agent encodes each raw Dict
observation with the encoder saved in that configuration (see :mod:`dpf_gym.rl.encoder_config`),
so it needs nothing but the observation. Predictions are deterministic (the policy mean)
unless ``deterministic=False`` is given here or to :meth:`predict`. The action goes through a
local layer when one is asked for (``safety_filter=true``, ``orca_layer=true``) or, with
``safety_filter`` unset, when the policy's configuration records one (``"local_layer":
"safety_filter"``: the ensembles of ``dpf-gym ensemble``, the shipped general policy among
them, whose fallback route ignores the bodies); ``safety_filter=false`` plays any policy alone.

stable-baselines3 and torch are imported only when an agent is built, so importing this
module never fails without the ``rl`` extra; building one then raises an ImportError that
says ``pip install dpf_gym[rl]``.

Errors: a missing model file, or an env id with no shipped policy, raises
:class:`~dpf_gym.rl.policy.PolicyNotFoundError` (a FileNotFoundError and a ValueError); a
corrupt zip, an unreadable configuration or a model trained on other observation shapes
raises :class:`~dpf_gym.rl.policy.PolicyFileError` (a ValueError), naming the file and
the mismatch. A model used on another env than it was trained on (an ``env_id`` other than
the recorded one, or, at reset, another world: map size, resolution, robot radius, static
layout) raises :class:`~dpf_gym.rl.policy.PolicyEnvMismatchError` naming both, unless
``allow_other_env=True``. A general policy (encoder version 3, trained over several worlds
and recorded ``"general": true``) acts on any env whose observation shapes fit: no env id or
world refusal.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from gymnasium import spaces

from dpf_gym.agents.base import Agent
from dpf_gym.agents.safety import SafetyParams, check_safety_params, policy_safety_filter

__all__ = ["RLAgent", "RLParams"]


@dataclasses.dataclass(frozen=True)
class RLParams(SafetyParams):
    """Parameters of :class:`RLAgent` (plus the shared safety filter's,
    :class:`~dpf_gym.agents.safety.SafetyParams`).

    Attributes:
        safety_filter: pass the policy's action through the shared velocity safety filter
            (:class:`~dpf_gym.agents.safety.VelocitySafetyFilter`, the one every planner
            takes) whenever a moving body is perceived: a shielded policy
            (``rl:safety_filter=true``); False plays the policy alone. Unset (None): what
            the policy's configuration records as its local layer (``"local_layer":
            "safety_filter"``: the shipped general ensemble, which was designed and chosen
            through the filter), else alone; with ``orca_layer`` alone the ORCA layer.
        orca_layer: send the policy's action as the preferred velocity of the ``orca``
            agent's ORCA layer (:class:`~dpf_gym.agents.orca_agent.ORCALocalLayer`, with
            that agent's tuned defaults, the layer ``dpf_plus`` uses): the policy chooses
            where to go, ORCA keeps it off the perceived bodies and the blocks
            (``rl:orca_layer=true``). Needs the ``[baselines]`` extra (navground); not with
            ``safety_filter=true`` (it replaces a recorded filter).
        env_id: env id whose shipped policy to load (used when ``model_path`` is None).
        model_path: a model zip written by ``dpf-gym train`` (overrides ``env_id``).
        deterministic: act with the policy mean; False samples from the policy.
        device: torch device for inference.
        allow_other_env: act on an env other than the one the model was trained on
            (another ``env_id`` than the recorded one, or another world at reset); refused
            by default with :class:`~dpf_gym.rl.policy.PolicyEnvMismatchError`.
        general: play the shipped general policy even on an id that has a specialised one
            (``rl:general=true``, to set the two side by side); with ``model_path``, refused.
        policy: play the shipped policy of this stem (``rl:policy=general_ppo``: a file
            ``dpf_gym/policies/STEM.zip``), whatever the env id; an unknown stem is refused
            with the shipped ones listed; with ``model_path`` or ``general``, refused.
        torch_threads: torch's intra-op threads, set for the whole process when the agent is
            built (``torch.set_num_threads``); 0 leaves torch's setting alone. One thread is
            what training used and is the fastest for these small MLPs: with torch's default
            (one per core) a step on a busy 2-core machine costs milliseconds instead of a
            fraction of one (``scripts/bench_rl_inference.py``).
        ensemble_gate_std: for an ensemble (``dpf-gym ensemble``): the spread of its
            members' outputs below which their mean correction is used (elsewhere the robot
            follows the route); None: the gate its configuration records. Refused for a
            model that is not an ensemble.
    """

    safety_filter: bool | None = None
    env_id: str | None = None
    model_path: str | None = None
    deterministic: bool = True
    device: str = "cpu"
    allow_other_env: bool = False
    general: bool = False
    policy: str | None = None
    torch_threads: int = 1
    orca_layer: bool = False
    ensemble_gate_std: float | None = None

    def __post_init__(self) -> None:
        check_safety_params(self, unset_means="the layer the policy's configuration records")
        if not isinstance(self.orca_layer, bool):
            raise ValueError(f"RLParams.orca_layer={self.orca_layer!r} must be true or false")
        if self.orca_layer and self.safety_filter:
            raise ValueError(
                "RLParams: orca_layer=True and safety_filter=True are two local layers; "
                "give one of them"
            )
        gate = self.ensemble_gate_std
        if gate is not None and (
            isinstance(gate, bool)
            or not isinstance(gate, (int, float))
            or not math.isfinite(gate)
            or gate < 0
        ):
            raise ValueError(
                f"RLParams.ensemble_gate_std={gate!r} must be a finite number >= 0 (or unset)"
            )
        if not isinstance(self.torch_threads, int) or self.torch_threads < 0:
            raise ValueError(
                f"RLParams.torch_threads={self.torch_threads!r} must be an int >= 0 (0: leave "
                "torch's setting alone)"
            )
        if self.general and self.model_path is not None:
            raise ValueError(
                "RLParams: general=True plays the shipped general policy, model_path another "
                "model; give one of them"
            )
        if self.policy is not None and (self.general or self.model_path is not None):
            raise ValueError(
                f"RLParams: policy={self.policy!r} names a shipped policy; general=True and "
                "model_path pick another: give one of them"
            )

    def uses_safety_filter(self, recorded_layer: str | None) -> bool:
        """Whether the agent passes its action through the shared safety filter, for a policy
        whose configuration records ``recorded_layer``
        (:func:`~dpf_gym.rl.policy.recorded_local_layer`): ``safety_filter`` when it is
        given; unset, the recorded layer, unless ``orca_layer`` replaces it."""
        if self.safety_filter is not None:
            return self.safety_filter
        return not self.orca_layer and recorded_layer == "safety_filter"

    def model_file(self) -> Any:
        """The model these parameters play: ``model_path``; else, with ``general``, the
        shipped general policy; else the policy shipped for ``env_id``
        (:func:`~dpf_gym.rl.policy.shipped_policy_path`: the specialised one, else the general
        one). Raises ValueError when neither ``env_id`` nor ``model_path`` is given, and
        :class:`~dpf_gym.rl.policy.PolicyNotFoundError` when nothing fitting is shipped."""
        from dpf_gym.rl.policy import (
            PolicyNotFoundError,
            shipped_general_policy,
            shipped_policy_by_stem,
            shipped_policy_path,
        )

        if self.policy is not None:
            return shipped_policy_by_stem(self.policy)
        if self.model_path is not None:
            return self.model_path
        if self.general:
            model_path = shipped_general_policy()
            if model_path is None:
                raise PolicyNotFoundError(
                    "rl:general=true: no general policy is shipped in dpf_gym/policies/; "
                    "train one with `dpf-gym train --env A --env B --encoder-version 4`"
                )
            return model_path
        if self.env_id is not None:
            return shipped_policy_path(self.env_id)
        raise ValueError(
            "the rl agent needs env_id (to load the policy shipped for that env) or "
            "model_path (a model zip written by `dpf-gym train`)"
        )


class RLAgent(Agent):
    """Acts with a trained SB3 policy from the observation alone; plans nothing."""

    name = "rl"
    Params = RLParams

    def __init__(
        self, observation_space: spaces.Space, action_space: spaces.Space, **params: Any
    ) -> None:
        super().__init__(observation_space, action_space, **params)
        from dpf_gym.rl.policy import load_policy

        model_path = self.params.model_file()
        self.policy = load_policy(model_path, observation_space, device=self.params.device)
        if self.params.torch_threads > 0:
            import torch

            torch.set_num_threads(self.params.torch_threads)
        if self.params.env_id is not None and not self.params.allow_other_env:
            self.policy.check_env_id(self.params.env_id)
        if self.params.ensemble_gate_std is not None:
            if not self.policy.members:
                raise ValueError(
                    f"rl:ensemble_gate_std is for an ensemble (dpf-gym ensemble); model "
                    f"{self.policy.model_path} is a single policy"
                )
            self.policy.gate_std = float(self.params.ensemble_gate_std)
        if self.params.orca_layer:
            from dpf_gym.agents.orca_agent import navground_core

            navground_core()  # fail at construction, naming the extra
        #: the action goes through the shared safety filter (given, or recorded by the policy)
        self.safety_filter = self.params.uses_safety_filter(self.policy.local_layer)
        self._safety = None
        self._layer = None

    @property
    def model_path(self) -> str:
        """The model file this agent acts with."""
        return str(self.policy.model_path)

    def _reset(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        """Nothing to plan (the policy is reactive). The map prior shows whether this is the
        world the policy was trained in, and a version-3 encoder takes its local map patch
        from it (and the robot facts from ``info["robot"]``)."""
        if not self.params.allow_other_env and "map_prior" in info:
            self.policy.check_world(info["map_prior"])
        self.policy.reset(info, observation)  # the route is planned here, not at step 0
        params: RLParams = self.params  # type: ignore[assignment]
        if self.safety_filter:
            with self.offline():  # the planners' safe grid, at their default margin
                self._safety = policy_safety_filter(
                    info["map_prior"], self.robot, dataclasses.replace(params, safety_filter=True)
                )
        if params.orca_layer:
            from dpf_gym.agents.orca_agent import ORCALocalLayer, ORCAParams

            with self.offline():
                self._layer = ORCALocalLayer(
                    info["map_prior"],
                    self.robot,
                    ORCAParams().layer(),
                    len(observation["obstacles_mask"]),
                )

    def _predict(self, observation: dict[str, np.ndarray], deterministic: bool) -> np.ndarray:
        action = self.policy.act(
            observation, deterministic=deterministic and self.params.deterministic
        )
        if self._safety is not None:
            return self._safety.filter_command(observation, np.asarray(action, np.float32))
        if self._layer is not None:
            speed = self.robot.max_speed_cm_s
            preferred = np.asarray(action, np.float64).reshape(2) * speed
            return (self._layer.command(observation, preferred) / speed).astype(np.float32)
        return action
