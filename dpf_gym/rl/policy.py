"""Load a trained policy (model zip + its configuration JSON) and act from raw observations.

File layout. ``dpf-gym train --out DIR`` writes ``DIR/model.zip``, ``DIR/config.json``,
``DIR/vecnormalize.pkl`` (reward-normalisation statistics, used only to resume training)
and ``DIR/learning_curve.json``. A shipped policy in ``dpf_gym/policies/`` is the same set
flattened under one stem: ``STEM.zip``, ``STEM.config.json``, ``STEM.vecnormalize.pkl``,
``STEM.learning_curve.json``. The configuration beside a model is found as
``STEM.config.json`` first, then ``config.json`` in the model's folder.

stable-baselines3 and torch are imported only inside :func:`load_policy`, so this module
(and :mod:`dpf_gym.rl.agent`) imports without the ``rl`` extra.
"""

from __future__ import annotations

import functools
import hashlib
import json
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from dpf_gym.rl.actor import NumpyActor
from dpf_gym.rl.encoder import ObservationEncoder
from dpf_gym.rl.encoder_config import EncoderConfig, observation_signature

__all__ = [
    "ALGORITHMS",
    "LOCAL_LAYERS",
    "POLICY_DIR",
    "LoadedPolicy",
    "PolicyEnvMismatchError",
    "PolicyFileError",
    "PolicyNotFoundError",
    "companion_path",
    "load_policy",
    "recorded_local_layer",
    "require_sb3",
    "describe_policy",
    "shipped_general_policy",
    "shipped_policy_by_stem",
    "shipped_policies",
    "shipped_policy_path",
]

#: algorithm name (``--algo``) -> stable-baselines3 class name
ALGORITHMS: dict[str, str] = {"ppo": "PPO", "sac": "SAC"}

#: where the shipped policies live (package data)
POLICY_DIR = Path(__file__).resolve().parent.parent / "policies"

_COMPANIONS = {
    "config": ("config.json", "config.json"),
    "vecnormalize": ("vecnormalize.pkl", "vecnormalize.pkl"),
    "learning_curve": ("learning_curve.json", "learning_curve.json"),
}


class PolicyFileError(ValueError):
    """A model file (or its configuration) is corrupt, incomplete or does not fit the env."""


class PolicyNotFoundError(PolicyFileError, FileNotFoundError):
    """A model file does not exist, or no policy is shipped for an env id."""


class PolicyEnvMismatchError(PolicyFileError):
    """A policy used on another env or world than it was trained on (see ``allow_other_env``)."""


def world_fingerprint(map_prior: Mapping[str, Any], layout_varies: bool) -> dict[str, Any]:
    """What identifies the world a policy acts in, from an env's ``info["map_prior"]``.

    Map size, grid resolution, robot radius and a hash of the static occupancy grid (None
    where the layout is drawn anew every episode, as on ``Random-v0``).
    """
    occupancy = np.ascontiguousarray(map_prior["occupancy"], dtype=bool)
    digest = hashlib.sha256(repr(occupancy.shape).encode() + np.packbits(occupancy).tobytes())
    return {
        "width_cm": float(map_prior["width_cm"]),
        "height_cm": float(map_prior["height_cm"]),
        "resolution_cm": float(map_prior["resolution_cm"]),
        "robot_radius_cm": float(map_prior["robot_radius_cm"]),
        "static_layout_sha256": None if layout_varies else digest.hexdigest()[:16],
    }


@functools.cache
def recorded_env_world(env_id: str) -> dict[str, Any] | None:
    """The world fingerprint of a preset id's fixed map (None for an id whose map is drawn
    anew per episode, or one that is not a dpf_gym preset): what a policy that records only
    its ``env_id`` was trained in."""
    import gymnasium as gym

    from dpf_gym.envs.ids import ENV_IDS

    if env_id not in ENV_IDS or env_id.endswith("Random-v0"):
        return None
    env = gym.make(env_id)
    try:
        _, info = env.reset(seed=0)
    finally:
        env.close()
    return world_fingerprint(info["map_prior"], layout_varies=False)


def _describe_world(world: Mapping[str, Any]) -> str:
    layout = world.get("static_layout_sha256")
    return (
        f"{world['width_cm']:g}x{world['height_cm']:g} cm at {world['resolution_cm']:g} cm cells, "
        f"robot radius {world['robot_radius_cm']:g} cm, static layout "
        + (layout if layout else "drawn per episode")
    )


def require_sb3() -> Any:
    """Import and return :mod:`stable_baselines3`, or raise an ImportError saying what to do."""
    try:
        import stable_baselines3
    except ImportError as error:
        raise ImportError(
            "the RL agent and `dpf-gym train` need stable-baselines3 and torch, which are not "
            "installed; install them with `pip install dpf_gym[rl]`"
        ) from error
    return stable_baselines3


def algorithm_class(algo: str) -> type:
    """The stable-baselines3 class for ``algo`` (``"ppo"`` or ``"sac"``)."""
    if algo not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algo!r}; valid algorithms: {sorted(ALGORITHMS)}")
    sb3 = require_sb3()
    return getattr(sb3, ALGORITHMS[algo])


def companion_path(model_path: str | Path, kind: str) -> Path:
    """Where the ``kind`` file (config, vecnormalize, learning_curve) of a model is.

    ``STEM.zip`` -> ``STEM.<kind file>`` if it exists, else ``<folder>/<kind file>``.
    Returns the first candidate when neither exists.
    """
    model_path = Path(model_path)
    flat_suffix, run_name = _COMPANIONS[kind]
    stem = model_path.name[: -len(".zip")] if model_path.name.endswith(".zip") else model_path.name
    flat = model_path.with_name(f"{stem}.{flat_suffix}")
    in_folder = model_path.with_name(run_name)
    if flat.exists() or not in_folder.exists():
        return flat
    return in_folder


def _read_config(model_path: Path) -> tuple[dict[str, Any], Path]:
    config_path = companion_path(model_path, "config")
    if not config_path.exists():
        raise PolicyFileError(
            f"model {model_path} has no configuration JSON beside it (looked for "
            f"{config_path} and {model_path.with_name('config.json')}); a model trained by "
            "`dpf-gym train` has one, and the agent needs it to encode observations as in training"
        )
    try:
        config = json.loads(config_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise PolicyFileError(
            f"configuration {config_path} of model {model_path} is not readable JSON: {error}"
        ) from error
    for key in ("algo", "env_id", "encoder", "observation_signature"):
        if not isinstance(config, dict) or key not in config:
            raise PolicyFileError(
                f"configuration {config_path} of model {model_path} lacks the field {key!r}; "
                "it was not written by `dpf-gym train`"
            )
    layer = config.get("local_layer")
    if layer is not None and layer not in LOCAL_LAYERS:
        raise PolicyFileError(
            f"configuration {config_path} of model {model_path} records local_layer={layer!r}; "
            f"known: {list(LOCAL_LAYERS)} (or no entry: the policy plays alone)"
        )
    return config, config_path


#: the local layers a policy's configuration may record as the one it plays through by
#: default (``"local_layer"``); ``rl:safety_filter=false`` plays such a policy alone
LOCAL_LAYERS: tuple[str, ...] = ("safety_filter",)


def recorded_local_layer(model_path: str | Path) -> str | None:
    """The local layer a policy's configuration records (``"local_layer"``: the one the
    ``rl`` agent plays it through unless told otherwise; ``"safety_filter"``: the shared
    velocity safety filter), or None: it plays alone. Reads only the configuration."""
    config, _ = _read_config(Path(model_path))
    return config.get("local_layer")


def _shipped_configs(policy_dir: str | Path | None) -> list[tuple[dict[str, Any], Path]]:
    """(configuration, model zip) of every complete policy shipped in ``policy_dir``."""
    policy_dir = Path(policy_dir) if policy_dir is not None else POLICY_DIR
    found = []
    for config_path in sorted(policy_dir.glob("*.config.json")):
        model_path = config_path.with_name(config_path.name[: -len(".config.json")] + ".zip")
        try:
            config = json.loads(config_path.read_text())
            config["env_id"]
        except (OSError, ValueError, KeyError, TypeError):
            continue  # not a policy configuration
        if model_path.exists():
            found.append((config, model_path))
    return found


def shipped_policies(policy_dir: str | Path | None = None) -> dict[str, Path]:
    """Env id -> model zip of every *specialised* policy shipped in ``policy_dir`` (default:
    the package's): one trained on that id alone, unless its configuration records
    ``"superseded_by"`` (the general policy does better there on the tune split; it still
    plays by name, ``rl:policy=STEM``). The general policy is :func:`shipped_general_policy`."""
    return {
        config["env_id"]: model_path
        for config, model_path in _shipped_configs(policy_dir)
        if not config.get("general", False) and not config.get("superseded_by")
    }


#: the stem of the general policy the ``rl`` agent plays when several general ones are shipped
DEFAULT_GENERAL_POLICY = "general_ensemble"


def shipped_general_policy(policy_dir: str | Path | None = None) -> Path | None:
    """The shipped map-general policy (encoder version 3, 4 or 5, trained over several worlds),
    or None when none is shipped. With several, :data:`DEFAULT_GENERAL_POLICY` when it is
    among them, else the first by file name (``rl:policy=STEM`` plays another)."""
    general = [path for config, path in _shipped_configs(policy_dir) if config.get("general")]
    for model_path in general:
        if model_path.name == f"{DEFAULT_GENERAL_POLICY}.zip":
            return model_path
    return general[0] if general else None


def shipped_policy_by_stem(stem: str, policy_dir: str | Path | None = None) -> Path:
    """The shipped model ``STEM.zip``; :class:`PolicyNotFoundError` listing the shipped stems
    when there is none."""
    shipped = {path.name[: -len(".zip")]: path for _, path in _shipped_configs(policy_dir)}
    if stem not in shipped:
        raise PolicyNotFoundError(
            f"rl:policy={stem!r}: no such shipped policy; shipped: {sorted(shipped)}"
        )
    return shipped[stem]


def shipped_policy_path(env_id: str, policy_dir: str | Path | None = None) -> Path:
    """The shipped model for ``env_id``: the policy specialised for that id when one is
    shipped, else the general policy; raises :class:`PolicyNotFoundError` naming the ids
    that have one when neither is.

    ``env_id`` is compared whole: an env spec with options (``Random-v0:n_moving=8``) is
    another world than its id's defaults, so it gets the general policy."""
    available = shipped_policies(policy_dir)
    if env_id in available:
        return available[env_id]
    general = shipped_general_policy(policy_dir)
    if general is not None:
        return general
    raise PolicyNotFoundError(
        f"no RL policy is shipped for env id {env_id!r}, and no general policy is shipped; "
        f"specialised policies exist for {sorted(available)}. Train one with `dpf-gym train "
        f"--env {env_id} --algo ppo --out DIR` and pass model_path='DIR/model.zip'"
    )


def describe_policy(model_path: str | Path) -> str:
    """One line naming a policy file and what it was trained on, for reports: ``"general_ppo
    (general: trained on Dynamic600x600-v0, ...)"`` or ``"static300x150_ppo (specialised:
    trained on Static300x150-v0 only)"``. Reads only the configuration."""
    model_path = Path(model_path)
    config, _ = _read_config(model_path)
    stem = model_path.name[: -len(".zip")] if model_path.name.endswith(".zip") else model_path.name
    if stem == "model":  # a training folder: DIR/model.zip
        stem = f"{model_path.parent.name}/model"
    ids = config.get("env_ids") or [config["env_id"]]
    short = ", ".join(str(i).split("/")[-1] for i in ids)
    if config.get("trainer") == "dagger":  # dpf-gym imitate
        if "ensemble" in config:  # dpf-gym ensemble
            ensemble = config["ensemble"]
            return (
                f"{stem} (general: ensemble of {len(ensemble['members'])} DAgger actors from "
                f"{config.get('expert')}, gate {ensemble.get('gate_std')}, trained on {short})"
            )
        return f"{stem} (general: DAgger from {config.get('expert')}, trained on {short})"
    if config.get("general", False):
        return f"{stem} (general: trained on {short})"
    return f"{stem} (specialised: trained on {short} only)"


class LoadedPolicy:
    """A trained SB3 model with the observation encoder it was trained with."""

    def __init__(
        self,
        model: Any,
        encoder: ObservationEncoder,
        config: Mapping[str, Any],
        model_path: Path,
    ) -> None:
        self.model = model
        self.encoder = encoder
        self.config = dict(config)
        self.model_path = model_path
        #: an ensemble (``"ensemble"`` in the configuration): its members' actors
        self.members: list[Any] = []
        #: the ensemble's gate: the members' spread of output below which their mean
        #: correction is used (None: not chosen yet; the agent must be given one)
        self.gate_std: float | None = None
        #: steps acted, and of them those on which the ensemble's correction was used
        self.steps = 0
        self.gate_open = 0

    @property
    def env_id(self) -> str:
        """The env id the policy was trained on (the first, for a general policy)."""
        return str(self.config["env_id"])

    @property
    def local_layer(self) -> str | None:
        """The local layer the configuration records (:func:`recorded_local_layer`)."""
        return self.config.get("local_layer")

    @property
    def general(self) -> bool:
        """A map-general policy (encoder version 3, recorded ``"general": true``): it acts in
        any world whose observation shapes fit, so no env id or world check refuses it."""
        return bool(self.config.get("general", False))

    def reset(
        self, info: Mapping[str, Any], observation: Mapping[str, np.ndarray] | None = None
    ) -> None:
        """Start an episode from the env's reset ``info`` (the encoder reads ``map_prior`` and
        ``robot`` for version 3; a no-op for versions 1 and 2). With the first
        ``observation``, the route to its goal is planned here (versions 4 and 5) rather than
        at the first action."""
        self.encoder.reset(info)
        if observation is not None:
            self.encoder.plan_route(observation)

    def check_env_id(self, env_id: str) -> None:
        """Raise :class:`PolicyEnvMismatchError` unless the policy was trained on ``env_id``
        (a general policy passes)."""
        if self.general:
            return
        if env_id != self.env_id:
            raise PolicyEnvMismatchError(
                f"model {self.model_path} was trained on {self.env_id!r}, not on {env_id!r}; "
                f"use a model trained on {env_id!r} (dpf-gym train --env {env_id}), or pass "
                "allow_other_env=True if you mean to run it there"
            )

    def check_world(self, map_prior: Mapping[str, Any]) -> None:
        """Raise :class:`PolicyEnvMismatchError` if ``map_prior`` (an env's reset info) shows
        another world than the one recorded at training. A model trained before worlds were
        recorded is checked against the world of the preset id it records; general policies,
        and such models of ``Random-v0``, pass."""
        if self.general:
            return
        trained = self.config.get("world") or recorded_env_world(self.env_id)
        if not trained:
            return
        here = world_fingerprint(map_prior, layout_varies=trained["static_layout_sha256"] is None)
        if here != trained:
            raise PolicyEnvMismatchError(
                f"model {self.model_path} was trained on {self.env_id!r} in a world of "
                f"{_describe_world(trained)}; this env's world is {_describe_world(here)}. Use "
                "a model trained on this env, or pass allow_other_env=True if you mean to run "
                "it here"
            )

    def act(self, observation: Mapping[str, np.ndarray], deterministic: bool = True) -> np.ndarray:
        """The normalised velocity command for one raw (Dict) observation.

        An ensemble acts deterministically: where its members' outputs spread by less than
        ``gate_std`` (their standard deviation over the members, averaged over the two
        components) it takes their mean correction, elsewhere none, so the robot follows
        the route (encoder version 5's zero output)."""
        if self.members:
            return self._act_ensemble(observation)
        action, _ = self.model.predict(
            self.encoder.encode(observation), deterministic=deterministic
        )
        return self.encoder.decode_action(action)  # version 5: a correction to the route

    def _act_ensemble(self, observation: Mapping[str, np.ndarray]) -> np.ndarray:
        if self.gate_std is None:
            raise ValueError(
                f"ensemble {self.model_path} has no gate recorded: give one "
                "(rl:ensemble_gate_std=X, chosen on tune seeds of the training worlds)"
            )
        x = self.encoder.encode(observation)[None]
        outputs = np.stack([member(x)[0] for member in self.members])
        self.steps += 1
        if float(outputs.std(axis=0).mean()) < self.gate_std:
            self.gate_open += 1
            return self.encoder.decode_action(outputs.mean(axis=0))
        return self.encoder.decode_action(np.zeros(2, dtype=np.float32))


def _check_signature(
    model_path: Path, trained: Mapping[str, Any], observation_space: spaces.Space
) -> None:
    here = observation_signature(observation_space)
    wrong = [
        f"{key}: trained on shape {tuple(trained.get(key, ()))}, this env gives {tuple(shape)}"
        for key, shape in here.items()
        if list(trained.get(key, [])) != list(shape)
    ]
    if wrong:
        raise PolicyFileError(
            f"model {model_path} does not fit this observation space ("
            + "; ".join(wrong)
            + "). It was trained with different sensor settings (e.g. another n_beams or "
            "max_tracked override); use a model trained on this env configuration"
        )


#: (path, size, mtime, algo, device) -> loaded SB3 model; inference never mutates a model,
#: so agents built once per episode (the compare runner) share one load
_MODEL_CACHE: dict[tuple, Any] = {}
_MODEL_CACHE_SIZE = 8


def _load_model(model_path: Path, algo: str, device: str) -> Any:
    require_sb3()  # also with a cached model: the agent needs SB3 to act
    stat = model_path.stat()
    key = (str(model_path.resolve()), stat.st_size, stat.st_mtime_ns, algo, device)
    if key in _MODEL_CACHE:
        return _MODEL_CACHE[key]
    cls = algorithm_class(algo)
    # Schedules are pickled closures; inference needs none of them, and replacing them
    # avoids unpickling code across Python versions.
    custom_objects = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": 0.2}
    try:
        model = cls.load(model_path, device=device, custom_objects=custom_objects)
    except Exception as error:  # SB3 raises many types for a bad archive
        raise PolicyFileError(
            f"model file {model_path} is not a readable stable-baselines3 {ALGORITHMS[algo]} "
            f"model: {type(error).__name__}: {error}"
        ) from error
    if len(_MODEL_CACHE) >= _MODEL_CACHE_SIZE:
        _MODEL_CACHE.pop(next(iter(_MODEL_CACHE)))
    _MODEL_CACHE[key] = model
    return model


def load_policy(
    model_path: str | Path,
    observation_space: spaces.Space | None = None,
    device: str = "cpu",
) -> LoadedPolicy:
    """Load a model trained by ``dpf-gym train`` and check it fits ``observation_space``.

    Args:
        model_path: the model zip (or a run folder holding ``model.zip``).
        observation_space: the env's Dict observation space; when given, its shapes must
            match the ones the model was trained on.
        device: torch device for inference.

    Raises:
        PolicyNotFoundError: the file does not exist.
        PolicyFileError: the zip or its configuration is corrupt, or the model does not fit
            ``observation_space``.
        ImportError: stable-baselines3 is not installed.
    """
    model_path = Path(model_path)
    if model_path.is_dir():
        model_path = model_path / "model.zip"
    if not model_path.is_file():
        raise PolicyNotFoundError(f"model file {model_path} does not exist")
    config, config_path = _read_config(model_path)
    try:
        encoder = ObservationEncoder(EncoderConfig.from_dict(config["encoder"]))
    except (TypeError, ValueError) as error:
        raise PolicyFileError(
            f"configuration {config_path} of model {model_path} has an invalid encoder: {error}"
        ) from error
    if observation_space is not None:
        _check_signature(model_path, config["observation_signature"], observation_space)
    if not zipfile.is_zipfile(model_path):
        raise PolicyFileError(
            f"model file {model_path} is not a zip archive (corrupt or truncated); "
            "retrain it or restore it from the package"
        )
    algo = config["algo"]
    if algo not in ALGORITHMS:
        raise PolicyFileError(
            f"configuration {config_path} names algorithm {algo!r}; valid: {sorted(ALGORITHMS)}"
        )
    model = _load_model(model_path, algo, device)
    model_shape = tuple(getattr(model.observation_space, "shape", ()) or ())
    if model_shape != encoder.observation_space.shape:
        raise PolicyFileError(
            f"model {model_path} expects observations of shape {model_shape}, but its "
            f"configuration {config_path} encodes shape {encoder.observation_space.shape}; "
            "the zip and the configuration do not belong together"
        )
    action_shape = tuple(getattr(model.action_space, "shape", ()) or ())
    if action_shape != (2,):
        raise PolicyFileError(
            f"model {model_path} outputs actions of shape {action_shape}; dpf_gym needs (2,)"
        )
    policy = LoadedPolicy(model, encoder, config, model_path)
    if "ensemble" in config:
        _load_members(policy, config, config_path, algo, device)
    return policy


def _load_members(
    policy: LoadedPolicy, config: Mapping[str, Any], config_path: Path, algo: str, device: str
) -> None:
    """An ensemble's members (their zips beside its configuration) as numpy actors."""
    ensemble = config["ensemble"]
    if not policy.encoder.residual:
        raise PolicyFileError(
            f"configuration {config_path} records an ensemble of encoder version "
            f"{policy.encoder.config.version}; an ensemble needs version 5 (it falls back to "
            "the route, version 5's zero output)"
        )
    for name in ensemble["members"]:
        path = config_path.parent / name
        if not path.is_file():
            raise PolicyNotFoundError(
                f"ensemble member {path} (listed in {config_path}) does not exist; refit the "
                "ensemble (dpf-gym ensemble RUN_DIR) or restore the file"
            )
        if not zipfile.is_zipfile(path):
            raise PolicyFileError(f"ensemble member {path} is not a zip archive (corrupt)")
        policy.members.append(NumpyActor.from_policy(_load_model(path, algo, device).policy))
    gate = ensemble.get("gate_std")
    policy.gate_std = None if gate is None else float(gate)
