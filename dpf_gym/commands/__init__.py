"""Subcommands of the ``dpf-gym`` CLI, one module each (see :mod:`dpf_gym.cli`)."""
