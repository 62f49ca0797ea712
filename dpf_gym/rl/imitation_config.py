"""The configuration of a ``dpf-gym imitate`` run: its fields, their checks, the recorded one.

:class:`ImitationConfig` holds everything a run depends on; :func:`validate` checks it before
any work starts (making each env once) and :func:`recorded_config` reads the one a run wrote,
as ``--resume`` and ``dpf-gym ensemble`` continue it. The algorithm is described in
:mod:`dpf_gym.rl.imitation`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
import shlex
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from dpf_gym.rl.encoder_config import ENCODER_VERSIONS, observation_signature
from dpf_gym.rl.wrappers import TRAIN_SEED_END

__all__ = [
    "HYPERPARAMETER_FILE_FORMAT",
    "RESUMABLE_FIELDS",
    "ImitationConfig",
    "ImitationConfigError",
    "canonical_env_ids",
    "check_count",
    "recorded_config",
    "validate",
]

#: the ``hyperparameters.json`` format written here (``"algo": "dagger"``)
HYPERPARAMETER_FILE_FORMAT = 1


class ImitationConfigError(ValueError):
    """An invalid imitation configuration (reported before any work starts)."""


@dataclasses.dataclass(frozen=True)
class ImitationConfig:
    """Everything one ``dpf-gym imitate`` run depends on (saved in ``config.json``).

    Attributes:
        env_ids: the worlds, played in turn, episode by episode: registered ids or env specs
            (``Random-v0:movingai_map=arena:cell_cm=10``, as ``compare --env`` takes them;
            :mod:`dpf_gym.evaluation.env_specs`), recorded by their canonical names.
        expert: the teacher, a non-privileged agent name or spec (``dpf_plus``).
        rounds: DAgger rounds after round 0 (0: behaviour cloning only).
        expert_episodes: round 0's episodes per world, driven by the expert.
        round_episodes: each later round's episodes per world, driven by the student.
        epochs: passes over all the aggregated data after each round.
        learning_rate: Adam's step size at the start of each round's fit.
        final_learning_rate: the step size at the end of each round's fit, reached by cosine
            annealing over its minibatches (``torch.optim.lr_scheduler.CosineAnnealingLR``);
            None (the default): ``learning_rate``, a constant step.
        batch_size: minibatch size.
        net_arch: hidden layer widths of the actor (and of the untrained critic).
        selection_episodes: tune episodes per world after each round.
        report_episodes: test episodes per world for the selected model.
        seed: base of the demonstration seeds (train split) and of torch's initialisation.
        encoder_version: the observation layout (3, 4 or 5: map-general; 5 is version 4 whose
            policy outputs a correction to the route direction, and the labels it is fitted to
            are those corrections).
        env_kwargs: ``gym.make`` overrides, the same for every world.
        workers: processes that play episodes (results do not depend on it).
        torch_threads: torch's threads while fitting (the weights depend on it).
        save_data: keep each round's labelled steps (``data/round_R.npz``, about 1.6 kB a
            step: some GB for a long run) so that the run can be resumed or extended
            (``--resume``); False keeps them in memory only.
        student_safety_filter: the student drives through the shared velocity safety filter
            (:class:`~dpf_gym.agents.safety.VelocitySafetyFilter`, as ``rl:safety_filter=true``
            plays it), in its rounds and in the selection episodes: DAgger then visits the
            states the filtered policy reaches (a stop in front of a body, a stall in a
            corridor) and the expert labels them. The expert and the report are unchanged
            (the report plays the policy alone). A resumed run may switch it on for its later
            rounds; each round's record names its driver.
        route_line_of_sight: encoder versions 4 and 5: the route direction is clipped to
            line of sight (:attr:`~dpf_gym.rl.encoder_config.EncoderConfig.route_line_of_sight`).
    """

    env_ids: tuple[str, ...]
    expert: str = "dpf_plus"
    rounds: int = 8
    expert_episodes: int = 250
    round_episodes: int = 100
    epochs: int = 8
    learning_rate: float = 1e-3
    final_learning_rate: float | None = None
    batch_size: int = 512
    net_arch: tuple[int, ...] = (256, 256)
    selection_episodes: int = 25
    report_episodes: int = 25
    seed: int = 0
    encoder_version: int = 4
    env_kwargs: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    workers: int = 2
    torch_threads: int = 2
    save_data: bool = True
    student_safety_filter: bool = False
    route_line_of_sight: bool = False

    def hyperparameters(self) -> dict[str, Any]:
        """The fitting and data settings, as written to ``hyperparameters.json``."""
        return {
            "expert": self.expert,
            "rounds": self.rounds,
            "expert_episodes": self.expert_episodes,
            "round_episodes": self.round_episodes,
            "epochs": self.epochs,
            "learning_rate": self.learning_rate,
            "final_learning_rate": self.final_learning_rate,
            "learning_rate_schedule": "cosine annealing over each round's fit",
            "batch_size": self.batch_size,
            "net_arch": list(self.net_arch),
            "activation_fn": "tanh",
            "loss": "mean squared error of the policy mean",
        }

    def command_line(self) -> str:
        """The ``dpf-gym imitate`` command that reproduces this run (without ``--out``)."""
        parts = ["dpf-gym", "imitate"]
        for env_id in self.env_ids:
            parts += ["--env", env_id]
        defaults = ImitationConfig(env_ids=self.env_ids)
        for field in dataclasses.fields(self):
            if field.name in ("env_ids", "workers"):
                continue
            value = getattr(self, field.name)
            if value == getattr(defaults, field.name):
                continue
            flag = "--" + field.name.replace("_", "-")
            if field.name == "save_data":
                parts.append("--no-save-data")
                continue
            if field.name in ("student_safety_filter", "route_line_of_sight"):
                parts.append(flag)
                continue
            if field.name == "net_arch":
                value = ",".join(str(v) for v in value)
            elif field.name == "env_kwargs":
                value = json.dumps(dict(value), sort_keys=True)
            parts += [flag, str(value)]
        return shlex.join(parts)


def check_count(name: str, value: Any, minimum: int = 1) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ImitationConfigError(f"{name} must be an integer >= {minimum}, got {value!r}")


def canonical_env_ids(env_ids: Sequence[str]) -> tuple[str, ...]:
    """Each world's canonical env-spec name (:mod:`dpf_gym.evaluation.env_specs`), read
    without building the env; :class:`ImitationConfigError` names a spec that cannot be read."""
    from dpf_gym.envs.specs import EnvSpecError, split_env_spec

    try:
        return tuple(split_env_spec(env_id).name for env_id in env_ids)
    except EnvSpecError as error:
        raise ImitationConfigError(str(error)) from None


def validate(config: ImitationConfig) -> tuple[Any, Any]:
    """Check ``config`` (makes each env once; plays nothing). Returns the first world's
    observation and action spaces.

    Raises:
        ImitationConfigError: naming the bad field and what is allowed.
    """
    from dpf_gym.agents import make_agent
    from dpf_gym.envs.specs import make_env

    _check_fields(config)
    spaces = None
    for env_id in config.env_ids:
        try:
            env = make_env(env_id, **dict(config.env_kwargs))
        except (TypeError, ValueError, OSError) as error:
            raise ImitationConfigError(f"env_kwargs for {env_id}: {error}") from error
        try:
            if spaces is None:
                spaces = (env.observation_space, env.action_space)
            elif observation_signature(env.observation_space) != observation_signature(spaces[0]):
                raise ImitationConfigError(
                    f"{env_id}'s observation shapes differ from {config.env_ids[0]}'s; one "
                    "policy needs one observation layout"
                )
            try:
                expert = make_agent(config.expert, env.observation_space, env.action_space)
            except (TypeError, ValueError) as error:
                raise ImitationConfigError(f"expert {config.expert!r}: {error}") from error
            if getattr(expert, "privileged", False):
                raise ImitationConfigError(
                    f"expert {config.expert!r} is privileged (it reads the bodies' future); "
                    "its labels would depend on what no observation carries. Use a "
                    "non-privileged agent such as dpf_plus or orca"
                )
        finally:
            env.close()
    return spaces


def _check_fields(config: ImitationConfig) -> None:
    """The checks of :func:`validate` that need no env: counts, seed, rates, layers,
    encoder version, the expert's name."""
    from dpf_gym.agents import AGENTS, agent_base_name

    if not config.env_ids:
        raise ImitationConfigError("env_ids is empty: give at least one --env")
    names = canonical_env_ids(config.env_ids)
    if len(set(names)) != len(names):
        raise ImitationConfigError(f"env ids repeat: {list(config.env_ids)}; give each once")
    for name in ("expert_episodes", "epochs", "batch_size", "selection_episodes"):
        check_count(name, getattr(config, name))
    for name in ("report_episodes", "rounds", "round_episodes"):
        check_count(name, getattr(config, name), minimum=0)
    if config.rounds > 0:
        check_count("round_episodes (needed when rounds > 0)", config.round_episodes)
    check_count("workers", config.workers)
    check_count("torch_threads", config.torch_threads)
    if isinstance(config.seed, bool) or not isinstance(config.seed, numbers.Integral):
        raise ImitationConfigError(f"seed must be an integer, got {config.seed!r}")
    if not 0 <= config.seed < TRAIN_SEED_END:
        raise ImitationConfigError(
            f"seed {config.seed} is outside the training seed range [0, {TRAIN_SEED_END})"
        )
    for name in ("learning_rate", "final_learning_rate"):
        rate = getattr(config, name)
        if rate is None and name == "final_learning_rate":
            continue
        if (
            isinstance(rate, bool)
            or not isinstance(rate, numbers.Real)
            or not (math.isfinite(rate) and rate > 0)
        ):
            raise ImitationConfigError(f"{name} must be a finite number > 0, got {rate!r}")
    if config.final_learning_rate is not None and config.final_learning_rate > config.learning_rate:
        raise ImitationConfigError(
            f"final_learning_rate {config.final_learning_rate} exceeds learning_rate "
            f"{config.learning_rate}; the step size anneals down, not up"
        )
    if not config.net_arch or any(
        isinstance(w, bool) or not isinstance(w, numbers.Integral) or w < 1 for w in config.net_arch
    ):
        raise ImitationConfigError(
            f"net_arch must be one or more positive layer widths, got {config.net_arch!r}"
        )
    if config.encoder_version not in ENCODER_VERSIONS or config.encoder_version < 3:
        raise ImitationConfigError(
            f"encoder_version {config.encoder_version!r}: imitation over worlds needs a "
            "map-general encoder, 3, 4 or 5"
        )
    if config.route_line_of_sight and config.encoder_version < 4:
        raise ImitationConfigError(
            f"route_line_of_sight needs encoder version 4 or 5 (the route features); got "
            f"encoder_version {config.encoder_version}"
        )
    if agent_base_name(config.expert) not in AGENTS:
        raise ImitationConfigError(
            f"unknown expert {config.expert!r}; valid agents: {sorted(AGENTS)}"
        )


def recorded_config(out_dir: str | Path, purpose: str = "--resume") -> ImitationConfig:
    """The configuration of the run in ``out_dir`` (its ``config.json``), as ``--resume``
    continues it.

    Raises:
        ImitationConfigError: no run there, or not one written by ``dpf-gym imitate``.
    """
    path = Path(out_dir) / "config.json"
    try:
        record = json.loads(path.read_text())
    except FileNotFoundError:
        raise ImitationConfigError(
            f"{purpose}: {path} does not exist; give the --out folder of a dpf-gym imitate run"
        ) from None
    except (OSError, json.JSONDecodeError) as error:
        raise ImitationConfigError(f"{purpose}: {path} cannot be read ({error})") from None
    if record.get("trainer") != "dagger" or "imitation" not in record:
        raise ImitationConfigError(
            f"{purpose}: {path} is not a dpf-gym imitate run (trainer "
            f"{record.get('trainer')!r}); give the --out folder of one"
        )
    fields = {f.name for f in dataclasses.fields(ImitationConfig)}
    values = {k: v for k, v in record["imitation"].items() if k in fields}
    values["env_ids"] = tuple(record["env_ids"])
    values["net_arch"] = tuple(values["net_arch"])
    values.setdefault("save_data", False)  # runs from before save_data kept none
    return ImitationConfig(**values)


#: what ``--resume`` may change in a recorded configuration: more rounds, another pool size,
#: the student's safety filter for the rounds still to run
RESUMABLE_FIELDS: tuple[str, ...] = ("rounds", "workers", "student_safety_filter")
