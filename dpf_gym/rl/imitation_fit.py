"""Fitting imitation's student: a fresh SB3 PPO actor, and Adam on the labelled steps."""

from __future__ import annotations

import math
from typing import Any

from dpf_gym.rl.encoder import ObservationEncoder
from dpf_gym.rl.encoder_config import EncoderConfig
from dpf_gym.rl.imitation_config import ImitationConfig
from dpf_gym.rl.imitation_data import RoundData

__all__ = ["fit_actor", "new_student"]


def fit_actor(policy: Any, data: RoundData, config: ImitationConfig, rng: Any) -> float:
    """``epochs`` passes of Adam on the policy mean's squared error, the step size annealed
    from ``learning_rate`` to ``final_learning_rate``; the last pass's loss."""
    import torch

    parameters = list(policy.mlp_extractor.policy_net.parameters()) + list(
        policy.action_net.parameters()
    )
    optimiser = torch.optim.Adam(parameters, lr=float(config.learning_rate))
    n = len(data)
    batches = config.epochs * math.ceil(n / config.batch_size)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(
        optimiser,
        T_max=max(batches, 1),
        eta_min=float(
            config.learning_rate
            if config.final_learning_rate is None
            else config.final_learning_rate
        ),
    )
    loss_sum = 0.0
    for _ in range(config.epochs):
        order = torch.randperm(n, generator=rng)
        loss_sum = 0.0
        for start in range(0, n, config.batch_size):
            index = order[start : start + config.batch_size]
            x, y = data.rows(index.numpy())
            latent = policy.mlp_extractor.policy_net(torch.from_numpy(x))
            loss = ((policy.action_net(latent) - torch.from_numpy(y)) ** 2).sum(dim=1).mean()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            schedule.step()
            loss_sum += loss.item() * len(index)
    return loss_sum / max(n, 1)


def new_student(config: ImitationConfig, encoder_config: EncoderConfig, seed: int) -> Any:
    """A freshly initialised SB3 PPO model of the run's actor (``torch.manual_seed(seed)``
    first, so the weights depend on ``seed`` alone)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from dpf_gym.envs.specs import make_env
    from dpf_gym.rl.wrappers import FlatObservation

    torch.manual_seed(seed)
    encoder = ObservationEncoder(encoder_config)
    # the PPO constructor needs an env for its spaces; it never steps it
    holder = DummyVecEnv(
        [lambda: FlatObservation(make_env(config.env_ids[0], **dict(config.env_kwargs)), encoder)]
    )
    model = PPO(
        "MlpPolicy",
        holder,
        seed=seed,
        device="cpu",
        verbose=0,
        policy_kwargs={
            "net_arch": list(config.net_arch),
            "activation_fn": torch.nn.Tanh,
            "log_std_init": -1.0,
        },
    )
    holder.close()
    return model
