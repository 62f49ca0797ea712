"""``dpf-gym render``: play one episode with a goal-seeking controller, save a GIF or PNG.

``--scenario FILE`` previews a YAML scenario file: a PNG of the world at reset, or a GIF of an
episode in it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dpf_gym.commands.options import output_path, whole_number

HELP = "play one episode with a simple goal-seeking controller and write a .gif or .png"

DEFAULT_ENV = "dpf_gym/Dynamic600x600-v0"
#: a GIF frame lasts whole hundredths of a second, and viewers slow frames under 20 ms down
MAX_FPS = 50


def _fps(text: str) -> int:
    value = whole_number(1)(text)
    if value > MAX_FPS:
        raise argparse.ArgumentTypeError(
            f"expected at most {MAX_FPS} frames per second, got {value} (a GIF frame lasts "
            "whole hundredths of a second, and viewers slow frames under 20 ms down)"
        )
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--env",
        default=None,
        help=f"env id (dpf-gym envs; 'dpf_gym/' may be left out; default {DEFAULT_ENV})",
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
    parser.add_argument(
        "--fps", type=_fps, default=15, help=f"GIF frames per second (1 to {MAX_FPS})"
    )


def run(args: argparse.Namespace) -> int:
    from dpf_gym.envs.rendering_io import render_episode
    from dpf_gym.evaluation.plan import resolve_env_id
    from dpf_gym.outputs import prepare_parent

    out = Path(args.out)
    if out.suffix.lower() not in (".gif", ".png"):
        raise SystemExit(f"--out must end in .gif or .png, got {out.name!r}")
    if args.scenario is not None and args.env is not None:
        print(
            f"dpf-gym render: error: --env {args.env} and --scenario {args.scenario} name two "
            "worlds; give one of them",
            file=sys.stderr,
        )
        return 2
    prepare_parent(out)  # before the episode is played, not after
    if args.scenario is not None:
        from dpf_gym.maps.scenario import ScenarioError

        try:
            summary = render_episode(
                DEFAULT_ENV, args.seed, out, every=args.every, fps=args.fps, scenario=args.scenario
            )
        except (OSError, ScenarioError) as error:
            raise SystemExit(f"error: {error}") from None
    else:
        env_id = resolve_env_id(args.env or DEFAULT_ENV)  # the ids compare accepts, the same way
        summary = render_episode(env_id, args.seed, out, every=args.every, fps=args.fps)
    print(summary)
    return 0
