"""Env specs: an env id with ``gym.make`` options, ``ID[:KEY=VALUE[:KEY=VALUE...]]``.

``dpf-gym compare --env`` (and ``dpf-gym explain``) take a spec wherever they take an env id,
so agents can be compared on held-out worlds without registering a new id::

    Random-v0:movingai_map=den312d:cell_cm=10
    Random-v0:static_density=0.2:n_moving=6
    Scenario-v0:scenario=examples/scenarios/corridor.yaml

A YAML scenario file plays as ``Scenario-v0:scenario=PATH`` (or a bundled scenario's name);
the file is read again by every process that runs an episode, so it must stay where it is
for as long as a run (and its resume) lasts; a comparison records its sha256 and a resume
refuses a changed file (:func:`dpf_gym.evaluation.plan.scenario_file_digest`).

``dpf_gym/`` may be left out of the id. Values are typed as in agent specs
(:func:`dpf_gym.agents.parse_agent_spec`): ``true``/``false``, ``none``, integers, floats,
JSON lists (``[4,12]``, read with :func:`json.loads`), or else strings (a value cannot
contain ``:``). Each key is
an option of ``gym.make(id, **options)`` (a field of the env config; see
:meth:`dpf_gym.config.EnvConfig.with_overrides`).

**The canonical name** (:attr:`EnvSpec.name`) is the full id (``dpf_gym/`` prefixed) followed
by the options *sorted by key*, each value written so that it reads back as the same value
(booleans ``true``/``false``, ``none``, numbers with ``repr``, lists as compact JSON): ``"Random-v0:n_moving=1:cell_cm=10"`` is
``"dpf_gym/Random-v0:cell_cm=10:n_moving=1"``. A spec without options is its plain id, so a
plain id names its env exactly as before. The canonical name is the env's name everywhere a
run stores one: the ``env_id`` column of ``records.csv``, ``config.json`` and its resume
check, ``summary.json``, the report's tables and figures, and the oracle join (by env and
seed: two specs of one id never join). Every process that runs an episode rebuilds the
``gym.make`` options from that name (:func:`make_env`), so a job needs to carry nothing else.

:func:`parse_env_spec` checks a spec before any episode runs: the id must be registered and
the env must build with the options; otherwise :class:`EnvSpecError` names the spec, the bad
key and what to change.
"""

from __future__ import annotations

import re
from typing import Any

from dpf_gym.envs import specs
from dpf_gym.envs.ids import SCENARIO_ENV_ID
from dpf_gym.envs.specs import RESERVED_OPTIONS, EnvSpec
from dpf_gym.evaluation.errors import EvaluationError

__all__ = [
    "RESERVED_OPTIONS",
    "EnvSpec",
    "EnvSpecError",
    "canonical_env_spec",
    "env_base_id",
    "env_kwargs",
    "env_short_name",
    "env_slug",
    "file_slug",
    "make_env",
    "parse_env_spec",
    "split_env_spec",
]


class EnvSpecError(EvaluationError, specs.EnvSpecError):
    """An env spec that cannot be read or built: unknown id, malformed ``KEY=VALUE``, an
    option the env does not have, or a value it refuses. The message names the spec and the
    key, and says what to change. It is both an
    :class:`~dpf_gym.evaluation.errors.EvaluationError` (a run that cannot start) and the
    envs layer's :class:`dpf_gym.envs.specs.EnvSpecError`."""


def split_env_spec(spec: str) -> EnvSpec:
    """Read a spec's id and options, without building the env (cheap: what each episode's
    process does with a job's canonical name); :func:`dpf_gym.envs.specs.split_env_spec`
    raising this module's :class:`EnvSpecError`.

    Raises:
        EnvSpecError: an empty spec, an unknown id, a part that is not ``KEY=VALUE``, a key
            set twice, a reserved key (:data:`RESERVED_OPTIONS`) or a malformed JSON value.
    """
    try:
        return specs.split_env_spec(spec)
    except specs.EnvSpecError as error:
        raise EnvSpecError(str(error)) from None


def _bad_keys(spec: EnvSpec, error: Exception) -> list[str]:
    """The options an env refused: those its message names, else those that fail alone."""
    import gymnasium as gym

    # an unknown option's message lists the valid ones after the unknown: read only its start
    message = str(error).split("valid options")[0]
    keys = [key for key, _ in spec.options]
    named = [
        key
        for key in keys
        if re.search(rf"(?<![A-Za-z0-9_]){re.escape(key)}(?![A-Za-z0-9_])", message)
    ]
    if len(named) == 1 or (named and len(named) < len(keys)):
        return named
    alone = []
    for key, value in spec.options:
        try:
            gym.make(spec.env_id, **{key: value}).close()
        except Exception:  # noqa: BLE001 - any refusal of this key alone
            alone.append(key)
    return alone or named or keys


def parse_env_spec(spec: str, validate: bool = True) -> EnvSpec:
    """``"ID:KEY=VALUE:..."`` -> :class:`EnvSpec`, checked by building the env (``validate``):
    ``gym.make(id, **options)`` must succeed, so a bad key or value fails here, not mid-run.

    Raises:
        EnvSpecError: what is wrong (see :func:`split_env_spec`), or the option(s) the env
            refused with its reason (for an unknown key, the valid option names).
    """
    parsed = split_env_spec(spec)
    if parsed.env_id == SCENARIO_ENV_ID and "scenario" not in parsed.kwargs:
        raise EnvSpecError(
            f"env spec {spec!r}: {SCENARIO_ENV_ID} needs the scenario to load: write "
            "Scenario-v0:scenario=FILE.yaml (a path) or Scenario-v0:scenario=NAME (a bundled "
            "one; dpf-gym envs lists them)"
        )
    if validate and parsed.options:
        import gymnasium as gym

        try:
            gym.make(parsed.env_id, **parsed.kwargs).close()
        except (TypeError, ValueError, OSError) as error:
            bad = _bad_keys(parsed, error)
            reason = str(error).split(" was raised from the environment creator")[0]
            which = "option" if len(bad) == 1 else "options"
            raise EnvSpecError(
                f"env spec {spec!r}: {parsed.env_id} refuses {which} "
                f"{', '.join(repr(k) for k in bad)}: {reason}. Fix or remove "
                f"{'it' if len(bad) == 1 else 'them'} (dpf-gym envs lists the ids; the "
                "options are the env config's fields)"
            ) from None
    return parsed


def canonical_env_spec(spec: str, validate: bool = True) -> str:
    """The canonical name of a spec (see the module doc); a plain id gives its full id."""
    return parse_env_spec(spec, validate=validate).name


def env_base_id(spec: str) -> str:
    """The registered id a spec (canonical or not) starts with."""
    return split_env_spec(spec).env_id


def env_kwargs(spec: str) -> dict[str, Any]:
    """The ``gym.make`` options of a spec (empty for a plain id)."""
    return split_env_spec(spec).kwargs


def make_env(spec: str, **kwargs: Any):
    """``gym.make`` of a spec: its id with its options and ``kwargs`` (which win);
    :func:`dpf_gym.envs.specs.make_env` raising this module's :class:`EnvSpecError`."""
    import gymnasium as gym

    parsed = split_env_spec(spec)
    return gym.make(parsed.env_id, **{**parsed.kwargs, **kwargs})


def env_short_name(spec: str) -> str:
    """A spec as titles show it: without the ``dpf_gym/`` prefix."""
    return spec.removeprefix(specs.PREFIX)


def file_slug(text: str) -> str:
    """``text`` as one file-name component: anything but letters, digits, ``.``, ``-``,
    ``=`` made ``_`` (so an agent spec such as ``rl:model_path=runs/x/model.zip`` names a
    file, not a folder)."""
    return re.sub(r"[^A-Za-z0-9.\-=]+", "_", text).strip("_")


def env_slug(spec: str) -> str:
    """A spec as file names use it: :func:`file_slug` of the short name (a plain id is its
    name after ``dpf_gym/``)."""
    return file_slug(env_short_name(spec))
