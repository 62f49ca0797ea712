"""ROS ``map_server`` maps: a YAML file beside a PGM/PNG image (any SLAM map of a building).

The YAML keys are those of ROS ``map_server`` (ROS 1) and ``nav2_map_server`` (ROS 2):

| key | meaning | default |
|---|---|---|
| ``image`` | the image file, relative to the YAML's folder | required |
| ``resolution`` | metres per pixel | required |
| ``origin`` | ``[x, y, yaw]``: map-frame pose (m, rad) of the image's lower-left pixel | required |
| ``negate`` | 0: white is free, black occupied; 1: the reverse | 0 |
| ``occupied_thresh`` | occupancy probability above which a pixel is occupied | 0.65 |
| ``free_thresh`` | occupancy probability below which a pixel is free | 0.196 |
| ``mode`` | ``trinary`` or ``scale`` (thresholds as above) or ``raw`` (value = percent) | trinary |

A pixel value ``x`` (0-255; colour channels averaged, alpha ignored) has occupancy
probability ``p = (255 - x) / 255`` (``x / 255`` with ``negate: 1``); in ``raw`` mode
``p = x / 100``, values above 100 unknown. ``p > occupied_thresh`` is occupied,
``p < free_thresh`` free, anything between is *unknown*, which dpf_gym counts as occupied: a
planner must not drive where the map has never seen. Row 0 of the image is the top of the map.

The world built from a map has its ``(0, 0)`` at the image's lower-left corner, which ROS places
at ``origin``: a map-frame point ``(x_m, y_m)`` is at ``((x_m - origin_x) * 100,
(y_m - origin_y) * 100)`` cm in the world. A rotated map (``yaw != 0``) is refused.

Images are read with Pillow. Before any pixel is decoded the memory a world of this map needs
is estimated (the image, and the occupancy grid the env rasterises at its ``resolution_cm``); a
map above ``max_memory_mb`` is refused with the estimate and the options that change it.
Every error names the file and the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dpf_gym.maps.rects import grid_to_rects

__all__ = [
    "RosMap",
    "load_ros_map",
    "estimate_memory_bytes",
    "DEFAULT_MAX_MEMORY_MB",
    "MODES",
]

#: the most memory a ROS map may need as a world unless the caller allows more
DEFAULT_MAX_MEMORY_MB = 2048.0
MODES = ("trinary", "scale", "raw")
#: bytes the env keeps per cell of its grid: occupancy and inflated (bool), the distance
#: transform used for inflation and the cost-to-go field (float64 each), and their temporaries
_GRID_BYTES_PER_CELL = 32
#: bytes per pixel while decoding: the image itself (up to 4 bands), its float32 probability
#: and two bool masks
_IMAGE_BYTES_PER_PIXEL = 4 + 4 + 2
_DEFAULTS = {"negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.196, "mode": "trinary"}
_KNOWN_KEYS = {"image", "resolution", "origin", *_DEFAULTS}


@dataclass(frozen=True)
class RosMap:
    """A ROS map read as a world's static layer.

    Attributes:
        path: the YAML file.
        image_path: the image it names.
        occupied: ``(rows, cols)`` bool, True = occupied or unknown; row 0 is the *bottom*
            row (the world grid's convention, :mod:`dpf_gym.grid`), i.e. the image flipped.
        resolution_cm: cm per pixel (the YAML's ``resolution`` x 100).
        origin_cm: map-frame position (cm) of the image's lower-left corner.
        n_unknown: pixels between the thresholds (counted as occupied).
    """

    path: Path
    image_path: Path
    occupied: np.ndarray
    resolution_cm: float
    origin_cm: tuple[float, float]
    n_unknown: int

    @property
    def width_cm(self) -> float:
        return self.occupied.shape[1] * self.resolution_cm

    @property
    def height_cm(self) -> float:
        return self.occupied.shape[0] * self.resolution_cm

    def rects_cm(self) -> tuple[tuple[float, float, float, float], ...]:
        """The occupied cells merged into few axis-aligned rectangles (world cm)."""
        return grid_to_rects(self.occupied, self.resolution_cm)


def estimate_memory_bytes(
    width_px: int, height_px: int, resolution_cm: float, grid_resolution_cm: float
) -> tuple[int, int]:
    """``(image bytes, grid bytes)`` a world of this map needs (see the module docstring)."""
    image = width_px * height_px * _IMAGE_BYTES_PER_PIXEL
    cols = math.ceil(width_px * resolution_cm / grid_resolution_cm)
    rows = math.ceil(height_px * resolution_cm / grid_resolution_cm)
    return image, rows * cols * _GRID_BYTES_PER_CELL


def _where(path: Path, node_lines: dict[str, int], key: str) -> str:
    line = node_lines.get(key)
    return f"{path}: line {line}: key {key!r}" if line else f"{path}: key {key!r}"


def _read_yaml(path: Path) -> tuple[dict[str, Any], dict[str, int]]:
    import yaml

    if path.is_dir():
        raise IsADirectoryError(
            f"ROS map {str(path)!r} is a folder; give the path of the map_server .yaml file in it"
        )
    if not path.is_file():
        raise FileNotFoundError(f"ROS map file {str(path)!r} does not exist")
    try:
        text = path.read_text(encoding="utf-8")
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f"{path}: line {mark.line + 1}" if mark is not None else str(path)
        raise ValueError(f"{where}: not valid YAML ({getattr(error, 'problem', error)})") from None
    except UnicodeDecodeError as error:
        raise ValueError(f"{path}: not a UTF-8 text file ({error.reason})") from None
    if not isinstance(data, dict):
        raise ValueError(
            f"{path}: a ROS map YAML must be a mapping with keys image, resolution, origin; "
            f"found {type(data).__name__}"
        )
    lines = {}
    if node is not None and hasattr(node, "value") and isinstance(node.value, list):
        for key_node, _ in node.value:
            lines[str(key_node.value)] = key_node.start_mark.line + 1
    return data, lines


def _number(path: Path, lines: dict[str, int], data: dict[str, Any], key: str) -> float:
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{_where(path, lines, key)}: must be a finite number, found {value!r}")
    return float(value)


def load_ros_map(
    path: str | Path,
    grid_resolution_cm: float | None = None,
    max_memory_mb: float = DEFAULT_MAX_MEMORY_MB,
) -> RosMap:
    """Read a ROS ``map_server`` YAML and its image.

    Args:
        path: the YAML file.
        grid_resolution_cm: the cell size (cm) of the grid the env will rasterise the map at
            (its ``resolution_cm``), for the memory estimate; default the map's own.
        max_memory_mb: refuse maps whose estimated memory as a world exceeds this.

    Raises:
        FileNotFoundError: the YAML or its image does not exist.
        ValueError: invalid YAML, a missing, unknown or invalid key, thresholds out of order,
            an image Pillow cannot read, or a map above ``max_memory_mb``; the message names
            the file and the key.
    """
    path = Path(path)
    data, lines = _read_yaml(path)
    options = _read_options(path, data, lines)
    image_path = _image_path(path, lines, options.image_name)
    resolution_cm = round(options.resolution_m * 100.0, 9)  # 0.07 m -> 7 cm, not 7.000000000000001
    grid_cm = resolution_cm if grid_resolution_cm is None else float(grid_resolution_cm)
    pixels = _read_pixels(path, lines, image_path, options, resolution_cm, grid_cm, max_memory_mb)
    if options.mode == "raw":
        probability = pixels / 100.0
        unknown_mask = pixels > 100.0
    else:
        probability = pixels / 255.0 if options.negate else (255.0 - pixels) / 255.0
        unknown_mask = None
    occupied = probability > options.occupied_thresh
    free = probability < options.free_thresh
    if unknown_mask is not None:
        occupied &= ~unknown_mask
        free &= ~unknown_mask
    blocked = ~free  # occupied, and unknown between the thresholds
    return RosMap(
        path=path,
        image_path=image_path,
        occupied=np.ascontiguousarray(blocked[::-1]),
        resolution_cm=resolution_cm,
        origin_cm=(float(options.origin[0]) * 100.0, float(options.origin[1]) * 100.0),
        n_unknown=int((blocked & ~occupied).sum()),
    )


@dataclass(frozen=True)
class _Options:
    """The checked keys of a ROS map YAML."""

    resolution_m: float
    origin: list
    negate: int
    occupied_thresh: float
    free_thresh: float
    mode: str
    image_name: str


def _read_options(path: Path, data: dict[str, Any], lines: dict[str, int]) -> _Options:
    """Check every key of the YAML (required, known, typed, thresholds in order)."""
    for key in ("image", "resolution", "origin"):
        if key not in data:
            raise ValueError(
                f"{path}: missing required key {key!r} (a ROS map YAML needs image, "
                "resolution, origin)"
            )
    unknown = sorted(set(data) - _KNOWN_KEYS)
    if unknown:
        raise ValueError(
            f"{_where(path, lines, unknown[0])}: unknown key; valid keys: {sorted(_KNOWN_KEYS)}"
        )
    options = {**_DEFAULTS, **data}
    resolution_m = _number(path, lines, options, "resolution")
    if resolution_m <= 0:
        raise ValueError(f"{_where(path, lines, 'resolution')}: must be > 0 m/pixel")
    origin = options["origin"]
    if (
        not isinstance(origin, list)
        or len(origin) != 3
        or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            for v in origin
        )
    ):
        raise ValueError(
            f"{_where(path, lines, 'origin')}: must be [x, y, yaw] (m, m, rad), found {origin!r}"
        )
    if origin[2] != 0:
        raise ValueError(
            f"{_where(path, lines, 'origin')}: yaw {origin[2]} is not supported (dpf_gym worlds "
            "are axis-aligned); rotate the image instead and set yaw to 0"
        )
    negate = options["negate"]
    if negate not in (0, 1) or isinstance(negate, float):
        raise ValueError(f"{_where(path, lines, 'negate')}: must be 0 or 1, found {negate!r}")
    occupied_thresh = _number(path, lines, options, "occupied_thresh")
    free_thresh = _number(path, lines, options, "free_thresh")
    if not 0.0 <= free_thresh < occupied_thresh <= 1.0:
        raise ValueError(
            f"{_where(path, lines, 'free_thresh')}: thresholds out of order: need "
            f"0 <= free_thresh < occupied_thresh <= 1, found free_thresh={free_thresh}, "
            f"occupied_thresh={occupied_thresh}"
        )
    mode = options["mode"]
    if mode not in MODES:
        raise ValueError(
            f"{_where(path, lines, 'mode')}: unknown mode {mode!r}; use one of {MODES}"
        )
    image_name = options["image"]
    if not isinstance(image_name, str) or not image_name:
        raise ValueError(
            f"{_where(path, lines, 'image')}: must be a file name, found {image_name!r}"
        )
    return _Options(resolution_m, origin, negate, occupied_thresh, free_thresh, mode, image_name)


def _image_path(path: Path, lines: dict[str, int], image_name: str) -> Path:
    """The image the YAML names, resolved as ROS does (against the YAML's folder)."""
    image_path = Path(image_name)
    if not image_path.is_absolute():
        image_path = path.parent / image_path
    if image_path.is_dir():
        raise IsADirectoryError(
            f"{_where(path, lines, 'image')}: {image_name!r} is a folder, not an image file"
        )
    if not image_path.is_file():
        raise FileNotFoundError(
            f"{_where(path, lines, 'image')}: image file {image_name!r} not found "
            f"(looked for {image_path})"
        )
    return image_path


def _read_pixels(
    path: Path,
    lines: dict[str, int],
    image_path: Path,
    options: _Options,
    resolution_cm: float,
    grid_cm: float,
    max_memory_mb: float,
) -> np.ndarray:
    """The image's grey values, after refusing a map whose world would need more memory
    than ``max_memory_mb`` (estimated from the image header, before any pixel is decoded)."""
    from PIL import Image, UnidentifiedImageError

    resolution_m = options.resolution_m
    try:
        with Image.open(image_path) as image:  # lazy: reads the header, not the pixels
            width_px, height_px = image.size
            image_bytes, grid_bytes = estimate_memory_bytes(
                width_px, height_px, resolution_cm, grid_cm
            )
            total_mb = (image_bytes + grid_bytes) / 2**20
            if total_mb > max_memory_mb:
                raise ValueError(
                    f"{path}: map {image_path.name} is {width_px}x{height_px} px at "
                    f"{resolution_m:g} m/px ({width_px * resolution_m:g} x "
                    f"{height_px * resolution_m:g} m); as a world it needs about "
                    f"{total_mb:,.1f} MB (image {image_bytes / 2**20:,.1f} MB + grid at "
                    f"resolution_cm={grid_cm:g}: {grid_bytes / 2**20:,.1f} MB), above "
                    f"max_memory_mb={max_memory_mb:g}; use a coarser resolution_cm, crop or "
                    "downsample the image, or raise max_memory_mb"
                )
            return _pixels(image, image_path)
    except (UnidentifiedImageError, OSError, Image.DecompressionBombError) as error:
        if isinstance(error, FileNotFoundError):
            raise
        raise ValueError(
            f"{_where(path, lines, 'image')}: cannot read image {options.image_name!r} ({error})"
        ) from None


def _pixels(image: Any, image_path: Path) -> np.ndarray:
    """Grey values 0-255 as float32: colour channels averaged, alpha ignored."""
    mode = image.mode
    if mode in ("1", "L", "P"):
        grey = np.asarray(image.convert("L"), dtype=np.float32)
    elif mode in ("LA", "RGB", "RGBA", "CMYK", "YCbCr"):
        rgb = np.asarray(image.convert("RGB"), dtype=np.float32)
        grey = rgb.mean(axis=2)
    else:
        raise ValueError(
            f"image {image_path.name}: pixel mode {mode!r} is not supported; save the map as an "
            "8-bit greyscale or RGB PGM/PNG"
        )
    return grey
