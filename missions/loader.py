"""Load a mission file: YAML -> pydantic model, with every error mapped to its file, line and field."""

from __future__ import annotations

import difflib
import types
from inspect import isclass
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_args, get_origin

from pydantic import BaseModel, Tag, ValidationError

from missions.checks import Terrain, check_mission
from missions.errors import Issue, MissionError
from missions.schema import Mission
from missions.yaml_source import YamlDocument


def load_mission(path: str | Path, *, terrain: Terrain | None = None) -> Mission:
    """Read, validate and check a mission file (and the .waypoints files it references).

    ``terrain(north, east) -> ground height above home (m)``, when given, is used to reject waypoints
    below the terrain; without it the ground is flat at the home's height.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionError.single(path, None, "", "no such mission file") from None
    except IsADirectoryError:
        raise MissionError.single(path, None, "", "is a directory, not a mission file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionError.single(path, None, "", f"cannot read: {exc}") from None
    return parse_mission(text, path, terrain=terrain)


def parse_mission(text: str, path: str | Path = "<mission>", *, terrain: Terrain | None = None) -> Mission:
    """Validate mission YAML text; ``path`` names it in errors and anchors relative route files."""
    path = Path(path)
    doc = YamlDocument(text, str(path))
    if not isinstance(doc.data, dict):
        raise MissionError.single(path, 1, "", "a mission file is a mapping (name:, duration_s:, legs:, ...), "
                                               f"got a {type(doc.data).__name__}")
    try:
        mission = Mission.model_validate(doc.data)
    except ValidationError as exc:
        raise MissionError(_issues(exc, doc)) from None
    mission._source = path
    issues = check_mission(mission, doc, path.parent, terrain)
    if issues:
        raise MissionError(issues)
    return mission


def _issues(exc: ValidationError, doc: YamlDocument) -> list[Issue]:
    merged: dict[tuple[int, str], list[str]] = {}
    for err in exc.errors(include_url=False):
        loc, kind = tuple(err["loc"]), err["type"]
        if kind == "extra_forbidden":
            where = doc.locate(loc, point_at_key=True)
            message = f"unknown key {loc[-1]!r}" + _allowed_hint(loc)
        elif kind in ("union_tag_invalid", "union_tag_not_found"):
            disc = str(err.get("ctx", {}).get("discriminator", "")).strip("'")
            where = doc.locate(loc + (disc,) if disc else loc)
            message = err["msg"]
        elif kind == "missing":
            where = doc.locate(loc)
            message = "required key is missing"
        else:
            where = doc.locate(loc)
            message = err["msg"].removeprefix("Value error, ")
            if kind.endswith("_type") or kind in ("literal_error", "enum"):
                message += f", got {err['input']!r}"
        messages = merged.setdefault((where.line, where.field), [])
        if message not in messages:
            messages.append(message)
    return [Issue(doc.path, line, field, " or ".join(msgs)) for (line, field), msgs in sorted(merged.items())]


def _allowed_hint(loc: tuple[Any, ...]) -> str:
    model = _model_at(loc[:-1])
    if model is None:
        return ""
    allowed = sorted(model.model_fields)
    close = difflib.get_close_matches(str(loc[-1]), allowed, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return f"{hint} (allowed: {', '.join(allowed)})"


def _unwrap(t: Any) -> Any:
    while get_origin(t) is Annotated:
        t = get_args(t)[0]
    return t


def _model_at(loc: tuple[Any, ...]) -> type[BaseModel] | None:
    """The model class a pydantic ``loc`` points into, for listing its allowed keys."""
    t: Any = Mission
    for item in loc:
        t = _step(t, item)
        if t is None:
            return None
    t = _unwrap(t)
    return t if isclass(t) and issubclass(t, BaseModel) else None


def _step(t: Any, item: Any) -> Any:
    t = _unwrap(t)
    origin = get_origin(t)
    if origin in (Union, types.UnionType):
        members = get_args(t)
        for m in members:
            meta = get_args(m)[1:] if get_origin(m) is Annotated else ()
            mu = _unwrap(m)
            if any(isinstance(x, Tag) and x.tag == item for x in meta):
                return mu
            if isclass(mu) and issubclass(mu, BaseModel) and any(
                    get_origin(f.annotation) is Literal and get_args(f.annotation) == (item,)
                    for f in mu.model_fields.values()):
                return mu
        rest = [m for m in members if m is not type(None)]
        return _step(rest[0], item) if len(rest) == 1 else None
    if origin is list:
        return get_args(t)[0] if isinstance(item, int) else None
    if isclass(t) and issubclass(t, BaseModel):
        f = t.model_fields.get(item)
        return f.annotation if f is not None else None
    return None
