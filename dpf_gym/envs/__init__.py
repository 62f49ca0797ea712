"""Gymnasium environments of dpf_gym."""

from dpf_gym.envs.dynamic_grid_env import DynamicGridEnv

__all__ = ["DynamicGridEnv"]
