"""A folder where a map file is expected, and a Ray that cannot start, are reported as what
they are, in one line that says what to do."""

from __future__ import annotations

import gymnasium as gym
import pytest

import dpf_gym  # noqa: F401 - registers the ids
from dpf_gym.evaluation.errors import EvaluationError


@pytest.mark.parametrize("option", ["ros_map", "movingai_map"])
def test_a_folder_given_as_a_map_says_it_is_a_folder(tmp_path, option):
    with pytest.raises(IsADirectoryError, match="is a folder"):
        gym.make("dpf_gym/Random-v0", **{option: str(tmp_path)})


def test_a_local_ray_that_cannot_start_names_what_to_do(monkeypatch):
    ray = pytest.importorskip("ray")
    from dpf_gym.evaluation.backends import make_backend
    from dpf_gym.evaluation.jobs import Job

    def fail(*args, **kwargs):
        raise Exception("The current node timed out during startup.")  # what Ray raises

    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    monkeypatch.setattr(ray, "init", fail)
    backend = make_backend("ray", 2)
    with pytest.raises(EvaluationError, match=r"cannot start a local Ray: .*--backend local"):
        backend.run([Job("dpf_gym/Static300x150-v0", "astar", 0)], lambda job, record: None)
