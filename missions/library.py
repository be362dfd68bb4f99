"""The shipped missions: ``missions/<name>.yaml``, installed as package data next to this module."""

from __future__ import annotations

from pathlib import Path

from missions.errors import MissionError
from missions.loader import load_mission
from missions.schema import Mission
from missions.waypoints import Terrain

LIBRARY_DIR = Path(__file__).resolve().parent


def list_missions() -> list[str]:
    """Names of the shipped missions, sorted."""
    return sorted(p.stem for p in LIBRARY_DIR.glob("*.yaml"))


def resolve(name_or_path: str | Path) -> Path:
    """A mission file from a library name (``zigzag``) or a path (``missions/zigzag.yaml``, any file).

    An existing path wins; otherwise a bare name, or a path whose file name is a library mission's
    (``missions/zigzag.yaml`` from another directory), resolves to the installed library file.
    """
    text = str(name_or_path)
    path = Path(text).expanduser()
    if path.is_file():
        return path
    names = list_missions()
    if path.suffix in ("", ".yaml", ".yml"):
        stem = path.stem if path.suffix else path.name
        if stem in names and (path.parent == Path(".") or path.parent.name == "missions"):
            return LIBRARY_DIR / f"{stem}.yaml"
    raise MissionError.single(text, None, "", f"no such mission file or library mission "
                                              f"(library: {', '.join(names)})")


def load(name_or_path: str | Path, *, terrain: Terrain | None = None) -> Mission:
    """``load_mission(resolve(name_or_path))``."""
    return load_mission(resolve(name_or_path), terrain=terrain)
