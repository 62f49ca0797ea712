"""Write the tiny ROS ``map_server`` map bundled for examples and tests.

``python scripts/make_tiny_ros_map.py`` writes ``dpf_gym/data/ros/tiny_room.pgm`` (60 x 40 px,
binary PGM, the values ``map_saver`` writes: 254 free, 0 occupied, 205 unknown) and
``tiny_room.yaml`` (0.05 m/px, so a 300 x 200 cm world). The room has a wall with a door in
the middle, a pillar, and an unexplored (unknown) corner.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from PIL import Image

OUT = Path(__file__).resolve().parents[1] / "dpf_gym" / "data" / "ros"
FREE, OCCUPIED, UNKNOWN = 254, 0, 205

YAML = """\
# A tiny ROS map_server map (made by scripts/make_tiny_ros_map.py): 60 x 40 px at 5 cm/px.
image: tiny_room.pgm
resolution: 0.05
origin: [-1.5, -1.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
"""


def tiny_room() -> np.ndarray:
    """The image, row 0 at the top (as ROS stores it)."""
    image = np.full((40, 60), FREE, dtype=np.uint8)
    image[:, 29:31] = OCCUPIED  # a wall across the room, x = 145-155 cm ...
    image[16:24, 29:31] = FREE  # ... with a door in the middle, y = 80-120 cm
    image[30:36, 12:18] = OCCUPIED  # a pillar near the bottom left
    image[0:8, 50:60] = UNKNOWN  # the unexplored top-right corner
    return image


def main() -> int:
    OUT.mkdir(parents=True, exist_ok=True)
    Image.fromarray(tiny_room(), mode="L").save(OUT / "tiny_room.pgm")
    (OUT / "tiny_room.yaml").write_text(YAML)
    print(f"wrote {OUT / 'tiny_room.pgm'} and {OUT / 'tiny_room.yaml'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
