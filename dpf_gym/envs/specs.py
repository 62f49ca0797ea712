"""Env specs read without building the env: ``ID[:KEY=VALUE[:KEY=VALUE...]]``.

An env spec is a registered env id with ``gym.make`` options
(``Random-v0:static_density=0.2:n_moving=6``); ``dpf_gym/`` may be left out of the id.
:func:`split_env_spec` reads one into an :class:`EnvSpec` (its full id and its options sorted
by key, whose :attr:`EnvSpec.name` is the canonical name) and :func:`make_env` builds the env
it names. Values are typed by :func:`spec_value`: ``true``/``false``, ``none``, integers,
floats, JSON lists, or else strings (:func:`spec_scalar` without the lists, as agent specs
read them). Checking a spec by building its env, and the names a run stores, are
:mod:`dpf_gym.evaluation.env_specs`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

from dpf_gym.envs.ids import ENV_IDS, SCENARIO_ENV_ID

__all__ = [
    "RESERVED_OPTIONS",
    "EnvSpec",
    "EnvSpecError",
    "format_spec_value",
    "make_env",
    "spec_scalar",
    "spec_value",
    "split_env_spec",
]

#: options a spec may not set: the runner sets ``privileged_info`` for privileged agents only,
#: and rendering is chosen by whoever draws
RESERVED_OPTIONS: tuple[str, ...] = ("privileged_info", "render_mode")

PREFIX = "dpf_gym/"


class EnvSpecError(ValueError):
    """An env spec that cannot be read: an empty spec, an unknown id, a part that is not
    ``KEY=VALUE``, a key set twice, a reserved key or a malformed value. The message names the
    spec and the key, and says what to change."""


@dataclass(frozen=True)
class EnvSpec:
    """A parsed env spec: the full registered ``env_id`` and its options sorted by key."""

    env_id: str
    options: tuple[tuple[str, Any], ...] = ()

    @property
    def kwargs(self) -> dict[str, Any]:
        """The ``gym.make`` options (fresh copies of list values)."""
        return {key: json.loads(json.dumps(value)) for key, value in self.options}

    @property
    def name(self) -> str:
        """The canonical spec string (see the module doc)."""
        return self.env_id + "".join(
            f":{key}={format_spec_value(value)}" for key, value in self.options
        )

    def __str__(self) -> str:
        return self.name


def spec_scalar(text: str) -> Any:
    """A spec value typed: ``true``/``false``, ``none``/``null``, int, float, or else the
    stripped string (agent specs; env specs add JSON lists on top)."""
    lowered = text.strip().lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    if lowered in ("none", "null"):
        return None
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text.strip()


def spec_value(text: str) -> Any:
    """A spec value typed: ``true``/``false``, ``none``/``null``, int, float, JSON list,
    or else the stripped string.

    Raises:
        ValueError: a value that starts like a JSON list (``[``) but is not valid JSON.
    """
    text = text.strip()
    if text[:1] == "[":
        try:
            return json.loads(text)
        except json.JSONDecodeError as error:
            raise ValueError(f"{text!r} is not valid JSON ({error.msg})") from None
    return spec_scalar(text)


def format_spec_value(value: Any) -> str:
    """A value as the canonical name writes it; :func:`spec_value` reads it back as ``value``."""
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value, separators=(",", ":"), sort_keys=True)
    return str(value)


def _resolve_id(name: str, spec: str) -> str:
    valid = [*ENV_IDS, SCENARIO_ENV_ID]
    for candidate in (name, f"{PREFIX}{name}"):
        if candidate in valid:
            return candidate
    raise EnvSpecError(
        f"unknown env id {name!r} in env spec {spec!r}; valid env ids: {', '.join(valid)} "
        "(Scenario-v0 with scenario=FILE.yaml or a bundled scenario's name)"
    )


def split_env_spec(spec: str) -> EnvSpec:
    """Read a spec's id and options, without building the env (cheap: what each episode's
    process does with a job's canonical name).

    Raises:
        EnvSpecError: an empty spec, an unknown id, a part that is not ``KEY=VALUE``, a key
            set twice, a reserved key (:data:`RESERVED_OPTIONS`) or a malformed JSON value.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise EnvSpecError(f"an env spec must be a non-empty string, got {spec!r}")
    name, *pairs = [part.strip() for part in spec.strip().split(":")]
    env_id = _resolve_id(name, spec)
    options: dict[str, Any] = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        key = key.strip()
        if not sep or not key or not text.strip():
            raise EnvSpecError(
                f"env spec {spec!r}: {pair!r} is not KEY=VALUE (write "
                "ID:KEY=VALUE:KEY=VALUE, e.g. Random-v0:static_density=0.2:n_moving=6)"
            )
        if key in options:
            raise EnvSpecError(f"env spec {spec!r} sets {key!r} twice; give each option once")
        if key in RESERVED_OPTIONS:
            raise EnvSpecError(
                f"env spec {spec!r}: option {key!r} cannot be set in a spec (the runner "
                "chooses it); leave it out"
            )
        try:
            value = spec_value(text)
        except ValueError as error:
            raise EnvSpecError(f"env spec {spec!r}: option {key!r}: {error}") from None
        if isinstance(value, float) and not math.isfinite(value):
            raise EnvSpecError(f"env spec {spec!r}: option {key!r} must be a finite number")
        options[key] = value
    return EnvSpec(env_id, tuple(sorted(options.items())))


def make_env(spec: str, **kwargs: Any):
    """``gym.make`` of a spec: its id with its options and ``kwargs`` (which win)."""
    import gymnasium as gym

    parsed = split_env_spec(spec)
    return gym.make(parsed.env_id, **{**parsed.kwargs, **kwargs})
