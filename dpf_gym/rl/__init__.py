"""Reinforcement-learning baselines: observation encoding, training, policy loading.

* :mod:`dpf_gym.rl.agent`: :class:`~dpf_gym.rl.agent.RLAgent`, the ``rl`` agent, registered
  by importing this package (``make_agent("rl", ...)`` then builds it).
* Observation encoding, plain numpy: :mod:`~dpf_gym.rl.encoder_config` (the layouts and
  their saved settings), :mod:`~dpf_gym.rl.encoder` (Dict -> flat unit-scaled vector),
  :mod:`~dpf_gym.rl.route_features` (the route direction and the coarse map patch).
* :mod:`dpf_gym.rl.wrappers`: the seed ranges, the training-seed, shaping and world-cycle
  wrappers and the picklable env factory; plain numpy and gymnasium.
* :mod:`dpf_gym.rl.policy`: load a trained model with its configuration and act from raw
  observations; the shipped policies in ``dpf_gym/policies/``; :mod:`dpf_gym.rl.actor`, a
  trained actor in numpy.
* :mod:`dpf_gym.rl.evaluation`: seeded evaluation on the raw env.
* :mod:`dpf_gym.rl.training`: :func:`~dpf_gym.rl.training.train` (``dpf-gym train``), over
  :mod:`~dpf_gym.rl.train_config`, :mod:`~dpf_gym.rl.train_validation`,
  :mod:`~dpf_gym.rl.train_envs` and :mod:`~dpf_gym.rl.provenance`.
* :mod:`dpf_gym.rl.imitation`: :func:`~dpf_gym.rl.imitation.imitate` (``dpf-gym imitate``),
  over :mod:`~dpf_gym.rl.imitation_config`, :mod:`~dpf_gym.rl.imitation_data` and
  :mod:`~dpf_gym.rl.imitation_fit`; :mod:`dpf_gym.rl.ensemble` (``dpf-gym ensemble``).
* :mod:`dpf_gym.rl.callbacks`: the evaluation callback (imports stable-baselines3).

Importing this package does not import stable-baselines3 or torch; training and loading a
model do, and raise an ImportError pointing at ``pip install dpf_gym[rl]`` without them.
"""

from __future__ import annotations

from dpf_gym.agents import register_agent
from dpf_gym.rl.agent import RLAgent, RLParams
from dpf_gym.rl.encoder import ObservationEncoder
from dpf_gym.rl.encoder_config import EncoderConfig
from dpf_gym.rl.policy import PolicyFileError, PolicyNotFoundError, shipped_policies
from dpf_gym.rl.wrappers import EVAL_SEED_START, REPORT_SEED_START, TRAIN_SEED_END, FlatObservation

__all__ = [
    "EVAL_SEED_START",
    "REPORT_SEED_START",
    "TRAIN_SEED_END",
    "EncoderConfig",
    "FlatObservation",
    "ObservationEncoder",
    "PolicyFileError",
    "RLAgent",
    "RLParams",
    "PolicyNotFoundError",
    "shipped_policies",
]

register_agent("rl", RLAgent)
