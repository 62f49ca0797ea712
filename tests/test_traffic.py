"""The traffic prior (:mod:`dpf_gym.agents.traffic`) and ``dpf_plus``'s ``traffic.weight``:
what a user relies on.

A prior counts, per 10 cm cell of a fixed map, the bodies an agent saw there per step the
cell was in view (in the tracker's range and line of sight over the map prior's blocks),
and the time the robot took per cm it drove there. It applies only on the map it was
learnt on. With ``traffic.weight`` the D-PF route costs add the weight times the time lost
along the route, so of two routes the robot takes the one where it was seen to lose less.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from scenario_world import open_scenario, scenario_text

import dpf_gym  # noqa: F401
from dpf_gym.agents import make_agent, traffic
from dpf_gym.agents.traffic import CELL_CM, TrafficCounter, TrafficPrior, map_key
from dpf_gym.evaluation.runner import agent_reset_info, run_episode

# two corridors from the west to the east side around a central block: north (y 110-150)
# and south (y 0-40), of the same length
TWO_WAYS = scenario_text("two_ways", "[[60, 40, 240, 110]]", (20, 75), (280, 75))


@pytest.fixture(scope="module")
def two_ways(tmp_path_factory):
    with open_scenario(tmp_path_factory, TWO_WAYS, "traffic") as world:
        yield world


def _observation(position, bodies=()):
    k = 8
    obs = {
        "position": np.asarray(position, dtype=np.float32),
        "obstacles_rel_pos": np.zeros((k, 2), np.float32),
        "obstacles_radius": np.zeros(k, np.float32),
        "obstacles_mask": np.zeros(k, np.float32),
    }
    for i, xy in enumerate(bodies):
        obs["obstacles_rel_pos"][i] = np.asarray(xy) - np.asarray(position)
        obs["obstacles_radius"][i] = 8.0
        obs["obstacles_mask"][i] = 1.0
    return obs


def _cell(xy):
    return int(xy[1] // CELL_CM), int(xy[0] // CELL_CM)


def test_view_stops_at_blocks_and_range(two_ways):
    _, _, info = two_ways
    counter = TrafficCounter(info["map_prior"], tracking_range_cm=150.0)
    counter.observe(_observation((25.0, 75.0)))
    seen = counter.prior().seen
    assert seen[_cell((25, 75))] == 1
    assert seen[_cell((45, 135))] == 1  # open, in range
    assert seen[_cell((150, 130))] == 0  # north corridor: hidden by the central block
    assert seen[_cell((150, 75))] == 0  # inside the block, behind its face
    assert seen[_cell((285, 75))] == 0  # out of range
    assert seen.sum() > 20


def test_rate_counts_bodies_per_step_in_view(two_ways):
    _, _, info = two_ways
    counter = TrafficCounter(info["map_prior"], tracking_range_cm=150.0)
    body = (45.0, 135.0)
    for step in range(10):
        # a body in the north-west corner on 4 of 10 steps; one behind the block every step
        bodies = [body] if step < 4 else []
        counter.observe(_observation((25.0, 75.0), bodies + [(150.0, 130.0)]))
    prior = counter.prior()
    rate = prior.rate(prior_steps=0.0)
    assert rate[_cell(body)] == pytest.approx(0.4)
    assert prior.bodies[_cell((150, 130))] == 0  # not in view: not counted
    assert prior.bodies.sum() == 4
    assert prior.body_radius_cm == pytest.approx(8.0)
    # few steps in view: shrunk towards the map's mean rate
    shrunk = prior.rate(prior_steps=10.0)
    assert shrunk[_cell(body)] < 0.4
    assert shrunk[_cell((45, 75))] > 0.0


def test_delay_is_the_time_lost_per_cm_driven(two_ways):
    _, _, info = two_ways
    counter = TrafficCounter(info["map_prior"], control_dt_s=0.1)
    counter.start_episode()
    # stands 10 steps at (25, 75), then drives east at full speed, 0.8 cm a step
    xs = [25.0] * 11 + [25.0 + 0.8 * k for k in range(1, 40)]
    for x in xs:
        counter.observe(_observation((x, 75.0)))
    prior = counter.prior()
    # each step is charged to the cell it began in: here the one of x in [20, 30)
    began = [a for a in xs[:-1] if 20.0 <= a < 30.0]
    driven = sum(b - a for a, b in zip(xs[:-1], xs[1:]) if 20.0 <= a < 30.0)
    assert prior.time_s[_cell((25, 75))] == pytest.approx(0.1 * len(began))
    assert prior.travel_cm[_cell((25, 75))] == pytest.approx(driven, abs=1e-3)
    grid = prior.delay_grid(info["map_prior"], max_speed_cm_s=8.0, prior_cm=0.0)
    assert grid[75, 25] == pytest.approx(8.0 * 0.1 * len(began) / driven - 1.0, rel=1e-3)
    assert grid[75, 45] == pytest.approx(0.0, abs=1e-3)  # driven at full speed
    # a new episode does not join its first position to the last one's
    counter.start_episode()
    counter.observe(_observation((285.0, 75.0)))
    assert counter.prior().travel_cm.sum() == pytest.approx(prior.travel_cm.sum())


def test_prior_applies_only_to_its_map(two_ways):
    _, _, info = two_ways
    prior = TrafficCounter(info["map_prior"]).prior()
    other = dict(info["map_prior"])
    occupancy = np.array(other["occupancy"], copy=True)
    occupancy[0, 0] = not occupancy[0, 0]
    other["occupancy"] = occupancy
    assert map_key(other) != map_key(info["map_prior"])
    with pytest.raises(ValueError, match="learnt on another map"):
        prior.delay_grid(other, 8.0)


def test_save_load_and_bad_files(tmp_path, two_ways):
    _, _, info = two_ways
    counter = TrafficCounter(info["map_prior"])
    counter.observe(_observation((25.0, 75.0), [(45.0, 135.0)]))
    prior = counter.prior(split="train")
    path = tmp_path / "p.npz"
    prior.save(path)
    back = TrafficPrior.load(path)
    assert back.key == prior.key and back.meta == prior.meta
    for name in ("seen", "bodies", "time_s", "travel_cm"):
        assert np.array_equal(getattr(back, name), getattr(prior, name)), name
    with pytest.raises(FileNotFoundError, match="learn_traffic"):
        TrafficPrior.load(tmp_path / "missing.npz")
    broken = tmp_path / "broken.npz"
    broken.write_bytes(path.read_bytes()[:100])
    with pytest.raises(ValueError, match="broken.npz is not a readable traffic prior"):
        TrafficPrior.load(broken)


def test_shipped_priors_are_the_preset_maps_and_train_seeds():
    for env_id in ("dpf_gym/Dynamic300x150-v0", "dpf_gym/Dynamic600x600-v0"):
        env = gym.make(env_id)
        _, info = env.reset(seed=123)
        prior = traffic.find_traffic_prior(info["map_prior"])
        assert prior is not None, env_id
        assert prior.meta["split"] == "train" and prior.meta["env_id"] == env_id
        assert prior.bodies.sum() > 0
        env.close()


@pytest.fixture
def prior_dir(tmp_path, monkeypatch):
    monkeypatch.setattr(traffic, "TRAFFIC_DIR", tmp_path)
    monkeypatch.setattr(traffic, "_found", {})
    monkeypatch.setattr(traffic, "_grids", {})
    return tmp_path


def _busy_prior(info, y_cm):
    """A prior in which the robot saw bodies all along one corridor (at height ``y_cm``)
    and drove through it at an eighth of full speed, and through the other at full speed."""
    counter = TrafficCounter(info["map_prior"], tracking_range_cm=400.0)
    bodies = [(x, y_cm) for x in (85.0, 125.0, 165.0, 205.0)]
    for y, step, seen in ((y_cm, 0.1, bodies), (150.0 - y_cm, 0.8, [])):
        counter.start_episode()
        for x in np.arange(60.0, 240.0, step):
            counter.observe(_observation((x, y), seen))
    return counter.prior(split="train")


def _route_side(env, observation, info, spec):
    agent = make_agent(spec, env.observation_space, env.action_space)
    agent.reset(observation, agent_reset_info(info, agent))
    path = np.asarray(agent.stats()["planned_path_cm"])
    # the route's height where it passes the block's middle (x = 150 cm)
    y = np.interp(150.0, path[:, 0], path[:, 1])
    return "north" if y > 75.0 else "south"


@pytest.mark.parametrize("busy_y, expected", [(130.0, "south"), (20.0, "north")])
def test_the_robot_takes_the_quiet_corridor(two_ways, prior_dir, busy_y, expected):
    env, observation, info = two_ways
    sides = {_route_side(env, observation, info, "dpf_plus:traffic.weight=0")}
    _busy_prior(info, busy_y).save(prior_dir / "two_ways.npz")
    assert _route_side(env, observation, info, "dpf_plus:traffic.weight=0") in sides
    assert _route_side(env, observation, info, "dpf_plus") == expected


def test_no_prior_on_this_map_plans_as_without(prior_dir):
    env_id = "dpf_gym/Dynamic300x150-v0"
    records = [
        run_episode(env_id, spec, 1_000_003) for spec in ("dpf_plus", "dpf_plus:traffic.weight=0")
    ]
    assert records[0].path_length_cm == records[1].path_length_cm
    assert records[0].steps == records[1].steps


@pytest.mark.parametrize(
    "name, bad", [("weight", -1.0), ("weight", math.nan), ("shrink", -5.0), ("weight", "busy")]
)
def test_bad_values_are_refused_by_name(two_ways, name, bad):
    env, _, _ = two_ways
    with pytest.raises(ValueError, match=f"traffic: TrafficParams.{name}"):
        make_agent("dpf_plus", env.observation_space, env.action_space, **{f"traffic.{name}": bad})


def test_learning_is_the_same_on_one_or_two_workers(tmp_path):
    script = Path(__file__).resolve().parent.parent / "scripts" / "learn_traffic.py"
    files = []
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        subprocess.run(
            [sys.executable, str(script), "dpf_gym/Dynamic300x150-v0", "--episodes", "4",
             "--rounds", "2", "--workers", str(workers), "--dir", str(out)],
            check=True, capture_output=True,
        )  # fmt: skip
        files.append(TrafficPrior.load(out / "Dynamic300x150-v0.npz"))
    one, two = files
    assert one.meta == two.meta and one.meta["split"] == "train" and one.meta["episodes"] == 4
    for name in ("seen", "bodies", "time_s", "travel_cm"):
        assert np.array_equal(getattr(one, name), getattr(two, name)), name
    assert one.bodies.sum() > 0


def test_learning_refuses_a_random_map_and_keeps_the_prior_there(tmp_path):
    script = Path(__file__).resolve().parent.parent / "scripts" / "learn_traffic.py"
    kept = tmp_path / "Random-v0.npz"
    kept.write_bytes(b"an earlier prior")
    run = subprocess.run(
        [sys.executable, str(script), "dpf_gym/Random-v0", "--episodes", "2", "--rounds", "1",
         "--workers", "1", "--dir", str(tmp_path)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert run.returncode == 2
    assert "another map on train seed" in run.stderr and "needs a fixed map" in run.stderr
    assert kept.read_bytes() == b"an earlier prior"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["Random-v0.npz"]  # no leftovers


@pytest.mark.parametrize("agent", ["astar", "orca"])
@pytest.mark.parametrize("busy_y, expected", [(130.0, "south"), (20.0, "north")])
def test_the_search_agents_take_the_quiet_corridor(two_ways, prior_dir, busy_y, expected, agent):
    if agent == "orca":
        pytest.importorskip("navground.core", reason="orca needs the baselines extra")
    env, observation, info = two_ways
    _busy_prior(info, busy_y).save(prior_dir / "two_ways.npz")
    assert _route_side(env, observation, info, f"{agent}:traffic_weight=4") == expected


def test_search_without_a_prior_plans_as_without(two_ways, prior_dir):
    env, observation, info = two_ways
    paths = []
    for spec in ("astar", "astar:traffic_weight=4"):
        agent = make_agent(spec, env.observation_space, env.action_space)
        agent.reset(observation, agent_reset_info(info, agent))
        paths.append(agent.stats()["planned_path_cm"])
    assert np.array_equal(paths[0], paths[1])


@pytest.mark.parametrize("name, bad", [("traffic_weight", -1.0), ("traffic_shrink", "busy")])
def test_search_agents_refuse_bad_traffic_values(name, bad):
    from dpf_gym.agents.astar_agent import SearchParams

    with pytest.raises(ValueError, match=name):
        SearchParams(**{name: bad})


def test_a_large_map_is_counted_without_a_whole_view_table():
    # 20 m x 20 m at 1 cm: 40,000 coarse cells, whose full view table would take 1.6 GB
    prior = {
        "occupancy": np.zeros((2000, 2000), dtype=bool),
        "resolution_cm": 1.0,
        "origin_cm": np.zeros(2),
        "robot_radius_cm": 10.0,
    }
    counter = TrafficCounter(prior, tracking_range_cm=150.0)
    counter.start_episode()
    for x in (1000.0, 1000.8):
        counter.observe(_observation((x, 1000.0), [(1055.0, 1005.0)]))
    learnt = counter.prior()
    assert learnt.seen.shape == (200, 200)
    # the cells in range: about pi * 15^2 of them, each seen twice
    assert learnt.seen.sum() == pytest.approx(2 * np.pi * 15**2, rel=0.05)
    assert learnt.bodies[_cell((1055, 1005))] == 2
