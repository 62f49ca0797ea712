"""Scenario factors of a sweep: which env options a sweep may vary, and what a cell means.

A *factor* is an env config field that ``gym.make(env_id, **overrides)`` accepts
(:meth:`dpf_gym.config.EnvConfig.override_names`: ``n_moving``, ``crossing_phase``,
``max_speed_cm_s``, ``obstacle_range_cm``...) or a derived factor of
:data:`DERIVED_FACTORS`. A *cell* is one value per factor, ``((name, value), ...)``, and
:func:`cell_env_kwargs` turns it into the ``gym.make`` overrides that run it.

Two factors need a rule on the fixed-layout ids (the paper's presets, whose moving bodies
are a list in the scenario file):

* ``n_moving`` on a preset keeps the **first N moving bodies** of the scenario, in file order
  (``dpf_gym/Dynamic600x600-v0`` has 7: N in 0..7). A larger N is refused with a message
  naming ``dpf_gym/Random-v0``, where ``n_moving`` is the number of bodies drawn per episode.
* ``speed_ratio`` (derived) is the moving bodies' speed over the robot's maximum speed. For a
  value r, every body's ``speed_cm_s_range`` is multiplied by one scale ``k`` chosen so that
  the mean midpoint of the ranges of **all** the world's bodies equals ``r * max_speed_cm_s``
  (the robot's speed in the same cell, so it combines with a ``max_speed_cm_s`` factor). The
  spread of each range and the bodies' relative speeds are kept, and a body has the same
  speed in every ``n_moving`` cell of the same r. On ``dpf_gym/Random-v0`` the drawn range
  ``moving_speed_cm_s_range`` is scaled so that its midpoint is ``r * max_speed_cm_s``.
  Presets as shipped: Dynamic600x600 r = 0.80, Random-v0 r = 1.0 (robot 8 cm/s).

Values given as text (the command line) are read against the field's type: whole numbers,
decimals, ``true``/``false``, ``none``, words; a pair (a ``..._range`` field) is written
``LOW:HIGH``.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from dpf_gym.evaluation.errors import EvaluationError

__all__ = [
    "DERIVED_FACTORS",
    "Cell",
    "FactorError",
    "cell_env_kwargs",
    "cell_label",
    "check_cell",
    "factor_meaning",
    "factor_names",
    "parse_factor_text",
    "resolve_factors",
]

#: derived factors (not config fields) and what they mean
DERIVED_FACTORS: dict[str, str] = {
    "speed_ratio": "moving bodies' speed over the robot's max speed (scales every body's "
    "speed_cm_s_range, and Random-v0's moving_speed_cm_s_range)",
}

#: one value per factor, in the plan's factor order
Cell = tuple[tuple[str, Any], ...]


class FactorError(EvaluationError):
    """A factor that cannot be swept: an unknown name, a bad value, a cell the env refuses."""


def factor_names() -> list[str]:
    """Every name ``--factor`` accepts: the env override names and the derived factors."""
    from dpf_gym.config import EnvConfig

    names = set(EnvConfig.override_names()) | set(DERIVED_FACTORS)
    return sorted(names)


def factor_meaning(env_id: str, name: str) -> str:
    """One line on what a factor varies on ``env_id`` (for reports)."""
    if name in DERIVED_FACTORS:
        return DERIVED_FACTORS[name]
    from dpf_gym.config import EnvConfig

    section = EnvConfig.override_names().get(name, "?")
    if name == "n_moving" and _base_config(env_id).world.random is None:
        count = len(_base_config(env_id).world.moving_bodies)
        return f"the first N of the scenario's {count} moving bodies, in file order"
    return f"env config field ({section} section)"


@functools.lru_cache(maxsize=16)
def _base_config(env_id: str) -> Any:
    import gymnasium as gym

    env = gym.make(env_id)
    try:
        return env.unwrapped.config
    finally:
        env.close()


def _current_value(env_id: str, name: str) -> Any:
    """The value the env id has for a config field (None where it has none)."""
    from dpf_gym.config import EnvConfig

    config = _base_config(env_id)
    section = EnvConfig.override_names()[name]
    if section == "random":
        from dpf_gym.config import RandomWorldConfig

        # a fixed-layout id has no random section: its defaults give the field's type
        random = config.world.random or RandomWorldConfig()
        return getattr(random, name)
    return getattr(getattr(config, section), name)


_TRUE = {"true", "yes", "on", "1"}
_FALSE = {"false", "no", "off", "0"}


def _coerce(name: str, text: Any, current: Any) -> Any:
    """``text`` as a value of the field whose current value is ``current``."""
    if not isinstance(text, str):
        if isinstance(current, float) and isinstance(text, int) and not isinstance(text, bool):
            return float(text)
        if isinstance(current, tuple) and isinstance(text, list):
            return tuple(text)
        return text
    word = text.strip()
    try:
        if isinstance(current, bool):
            if word.lower() in _TRUE:
                return True
            if word.lower() in _FALSE:
                return False
            raise ValueError("expected true or false")
        if isinstance(current, int):
            return int(word)
        if isinstance(current, float):
            return float(word)
        if isinstance(current, tuple):
            if current and not all(isinstance(v, (int, float)) for v in current):
                raise ValueError("this field cannot be swept from text")
            parts = [float(part) for part in word.split(":")]
            if len(parts) != len(current) and current:
                raise ValueError(f"expected {len(current)} numbers written LOW:HIGH")
            return tuple(parts)
    except ValueError as error:
        raise FactorError(
            f"--factor {name}: bad value {text!r} ({error}); {name} is "
            f"{type(current).__name__}-valued, e.g. {name}={_example(current)}"
        ) from None
    if word.lower() == "none":
        return None
    return word


def _example(current: Any) -> str:
    if isinstance(current, tuple):
        return ":".join(str(v) for v in current) or "LOW:HIGH"
    return str(current)


def _speed_ratio(text: Any) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise FactorError(
            f"--factor speed_ratio: bad value {text!r}; expected a number > 0 (e.g. 0.5,1,1.5)"
        ) from None
    if not value > 0 or value != value or value == float("inf"):
        raise FactorError(f"--factor speed_ratio: bad value {text!r}; expected a number > 0")
    return value


def parse_factor_text(text: str) -> tuple[str, list[str]]:
    """``"NAME=V1,V2,..."`` -> ``(NAME, ["V1", "V2", ...])`` (values still text).

    Raises:
        FactorError: no ``=``, no name, or no value.
    """
    name, sep, values = text.partition("=")
    name = name.strip()
    parts = [part.strip() for part in values.split(",")] if sep else []
    if not sep or not name or not parts or any(not part for part in parts):
        raise FactorError(
            f"--factor {text!r}: expected NAME=V1,V2,... (e.g. n_moving=0,2,4); valid names: "
            f"{', '.join(factor_names())}"
        )
    return name, parts


def resolve_factors(
    env_id: str, factors: Mapping[str, Sequence[Any]] | Iterable[tuple[str, Sequence[Any]]]
) -> tuple[tuple[str, tuple[Any, ...]], ...]:
    """Check names and read values: ``((name, (value, ...)), ...)`` in the given order.

    Each value is then checked alone in :func:`check_cell` terms, so a bad value names its
    factor before any combination is tried.

    Raises:
        FactorError: an unknown name (the message lists the valid ones), a factor given
            twice, no values, a value of the wrong type or one the env refuses.
    """
    items = list(factors.items()) if isinstance(factors, Mapping) else list(factors)
    if not items:
        raise FactorError("a sweep needs at least one --factor NAME=V1,V2,...")
    valid = factor_names()
    resolved: list[tuple[str, tuple[Any, ...]]] = []
    for name, values in items:
        if name not in valid:
            raise FactorError(f"unknown factor {name!r}; valid factors: {', '.join(valid)}")
        if name in dict(resolved):
            raise FactorError(f"--factor {name} is given twice; give its values once")
        if isinstance(values, (str, bytes)) or not list(values):
            raise FactorError(f"--factor {name}: expected a list of values, got {values!r}")
        if name in DERIVED_FACTORS:
            typed = tuple(_speed_ratio(v) for v in values)
        else:
            current = _current_value(env_id, name)
            typed = tuple(_coerce(name, v, current) for v in values)
        if len(set(typed)) != len(typed):
            raise FactorError(f"--factor {name}: a value is given twice in {list(values)!r}")
        for value in typed:
            check_cell(env_id, ((name, value),))
        resolved.append((name, typed))
    return tuple(resolved)


def cell_label(cell: Cell) -> str:
    """``"n_moving=4 speed_ratio=0.5"``."""
    return " ".join(f"{name}={value}" for name, value in cell)


def check_cell(env_id: str, cell: Cell) -> None:
    """Raise :class:`FactorError` naming the factor values if the env refuses the cell."""
    try:
        kwargs = cell_env_kwargs(env_id, cell)
        _base_config(env_id).with_overrides(kwargs)
    except FactorError:
        raise
    except (TypeError, ValueError) as error:
        raise FactorError(f"--factor {cell_label(cell)} on {env_id}: {error}") from None


def cell_env_kwargs(env_id: str, cell: Cell) -> dict[str, Any]:
    """The ``gym.make(env_id, **kwargs)`` overrides that run ``cell`` (see the module doc
    for ``n_moving`` on presets and ``speed_ratio``)."""
    config = _base_config(env_id)
    values = dict(cell)
    ratio = values.pop("speed_ratio", None)
    kwargs: dict[str, Any] = dict(values)
    world = config.world
    all_bodies = tuple(kwargs.get("moving_bodies", world.moving_bodies))
    if "n_moving" in kwargs and world.random is None:
        count = kwargs.pop("n_moving")
        if isinstance(count, bool) or not isinstance(count, int) or count < 0:
            raise FactorError(
                f"--factor n_moving: bad value {count!r}; expected a whole number >= 0"
            )
        if count > len(all_bodies):
            raise FactorError(
                f"--factor n_moving={count}: {env_id} has {len(all_bodies)} moving bodies, and on "
                f"a fixed-layout id n_moving keeps the first N of them (N <= {len(all_bodies)}); "
                "use --env dpf_gym/Random-v0 to draw any number of bodies"
            )
        kwargs["moving_bodies"] = all_bodies[:count]
    if ratio is not None:
        robot_speed = float(kwargs.get("max_speed_cm_s", config.robot.max_speed_cm_s))
        if world.random is not None:
            low, high = kwargs.get("moving_speed_cm_s_range", world.random.moving_speed_cm_s_range)
            scale = ratio * robot_speed / ((low + high) / 2.0)
            kwargs["moving_speed_cm_s_range"] = (low * scale, high * scale)
        if all_bodies:
            mean_mid = sum(sum(b.speed_cm_s_range) / 2.0 for b in all_bodies) / len(all_bodies)
            scale = ratio * robot_speed / mean_mid
            kept = kwargs.get("moving_bodies", all_bodies)
            kwargs["moving_bodies"] = tuple(
                dataclasses.replace(
                    body,
                    speed_cm_s_range=(
                        body.speed_cm_s_range[0] * scale,
                        body.speed_cm_s_range[1] * scale,
                    ),
                )
                for body in kept
            )
    return kwargs
