"""Data shipped inside the package: MovingAI maps, scenario files (the presets), a ROS map.

``dpf_gym/data/movingai/`` holds nine MovingAI maps and their ``.scen`` files, byte for byte
as published (provenance, citation and sha256 checksums in ``SOURCES.md`` beside them);
``dpf_gym/data/scenarios/`` the YAML scenario files of the paper presets;
``dpf_gym/data/ros/`` a tiny ROS ``map_server`` map for examples and tests.

A bundled MovingAI map is named by its file stem (``"den312d"``, ``"arena"``,
``"Berlin_1_256"``): :func:`resolve_movingai_map` turns such a name, or a path, into a file.
"""

from __future__ import annotations

from pathlib import Path

__all__ = [
    "DATA_DIR",
    "MOVINGAI_DIR",
    "SCENARIO_DIR",
    "ROS_DIR",
    "movingai_names",
    "movingai_path",
    "movingai_scen_path",
    "resolve_movingai_map",
    "scenario_names",
    "scenario_path",
]

DATA_DIR = Path(__file__).resolve().parents[1] / "data"
MOVINGAI_DIR = DATA_DIR / "movingai"
SCENARIO_DIR = DATA_DIR / "scenarios"
ROS_DIR = DATA_DIR / "ros"


def movingai_names() -> tuple[str, ...]:
    """The bundled MovingAI maps, by name (file stem), sorted case-insensitively."""
    return tuple(sorted((p.stem for p in MOVINGAI_DIR.glob("*.map")), key=str.lower))


def _known(name: str) -> str:
    stem = name[: -len(".map")] if name.endswith(".map") else name
    if stem not in movingai_names():
        raise ValueError(
            f"unknown bundled MovingAI map {name!r}; bundled maps: {list(movingai_names())} "
            "(or pass the path of a .map file)"
        )
    return stem


def movingai_path(name: str) -> Path:
    """The ``.map`` file of a bundled map; raises ValueError listing the names."""
    return MOVINGAI_DIR / f"{_known(name)}.map"


def movingai_scen_path(name: str) -> Path:
    """The ``.scen`` file that comes with a bundled map (``NAME-random-1.scen`` for the MAPF
    maps, ``NAME.map.scen`` for ``arena``)."""
    stem = _known(name)
    for candidate in (f"{stem}-random-1.scen", f"{stem}.map.scen"):
        if (MOVINGAI_DIR / candidate).is_file():
            return MOVINGAI_DIR / candidate
    raise ValueError(f"bundled map {stem!r} has no .scen file in {MOVINGAI_DIR}")


def resolve_movingai_map(name_or_path: str | Path) -> Path:
    """A MovingAI ``.map`` file from a bundled name or a path.

    An existing file wins over a bundled name of the same spelling. Raises
    FileNotFoundError naming the argument and the bundled names when it is neither.
    """
    path = Path(name_or_path)
    if path.is_file():
        return path
    if path.is_dir():
        raise IsADirectoryError(
            f"movingai_map={str(name_or_path)!r} is a folder; give a .map file in it or a "
            f"bundled map's name ({list(movingai_names())})"
        )
    text = str(name_or_path)
    stem = text[: -len(".map")] if text.endswith(".map") else text
    if "/" not in text and stem in movingai_names():
        return MOVINGAI_DIR / f"{stem}.map"
    raise FileNotFoundError(
        f"movingai_map={text!r} is neither a file nor a bundled map; bundled maps: "
        f"{list(movingai_names())}"
    )


def scenario_names() -> tuple[str, ...]:
    """The bundled YAML scenario files, by name (file stem)."""
    return tuple(sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml")))


def scenario_path(name: str) -> Path:
    """The file of a bundled scenario; raises ValueError listing the names."""
    path = SCENARIO_DIR / f"{name}.yaml"
    if not path.is_file():
        raise ValueError(f"unknown bundled scenario {name!r}; bundled: {list(scenario_names())}")
    return path
