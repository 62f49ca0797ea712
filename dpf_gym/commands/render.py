"""``dpf-gym render``: play one episode with a goal-seeking controller, save a GIF or PNG.

``--scenario FILE`` previews a YAML scenario file: a PNG of the world at reset, or a GIF of an
episode in it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dpf_gym.commands.options import output_path, whole_number

HELP = "play one episode with a simple goal-seeking controller and write a .gif or .png"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--env",
        default="dpf_gym/Dynamic600x600-v0",
        help="env id (dpf-gym envs; 'dpf_gym/' may be left out)",
    )
    parser.add_argument(
        "--scenario",
        default=None,
        help="a YAML scenario file to preview instead of --env (.png: the world at reset)",
    )
    parser.add_argument("--seed", type=whole_number(0), default=0, help="reset seed")
    parser.add_argument(
        "--out", type=output_path(), required=True, help="output file: .gif (animation) or .png"
    )
    parser.add_argument(
        "--every",
        type=whole_number(0),
        default=0,
        help="keep every N-th frame in a GIF (default 0: auto)",
    )
    parser.add_argument("--fps", type=whole_number(1), default=15, help="GIF frames per second")


def run(args: argparse.Namespace) -> int:
    from dpf_gym.envs.rendering_io import render_episode
    from dpf_gym.evaluation.plan import resolve_env_id
    from dpf_gym.outputs import prepare_parent

    out = Path(args.out)
    if out.suffix.lower() not in (".gif", ".png"):
        raise SystemExit(f"--out must end in .gif or .png, got {out.name!r}")
    prepare_parent(out)  # before the episode is played, not after
    if args.scenario is not None:
        from dpf_gym.maps.scenario import ScenarioError

        try:
            summary = render_episode(
                args.env, args.seed, out, every=args.every, fps=args.fps, scenario=args.scenario
            )
        except (OSError, ScenarioError) as error:
            raise SystemExit(f"error: {error}") from None
    else:
        env_id = resolve_env_id(args.env)  # the ids compare accepts, the same way
        summary = render_episode(env_id, args.seed, out, every=args.every, fps=args.fps)
    print(summary)
    return 0
