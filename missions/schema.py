"""The mission file format: pydantic v2 models of one YAML mission.

Conventions: distances in metres, speeds in m/s, angles in degrees (the file is for people), times in
seconds. Positions are ``north``/``east`` metres from home and ``alt`` metres above home (positive up),
or ``down`` (NED) where a leg accepts it. A "spread" is a number (fixed) or ``[min, max]`` (drawn
uniformly per episode from the seed). Models are strict (no "3" for 3), forbid unknown keys and reject
non-finite numbers; ``loader.load_mission`` maps every error to the file's line.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic_core import core_schema
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    GetCoreSchemaHandler,
    PrivateAttr,
    Tag,
    field_validator,
    model_validator,
)

# Limits that make a value "absurd" rather than merely unusual: a quadcopter intruder, a chase near home.
MAX_SPEED_MPS = 20.0
MAX_VERTICAL_SPEED_MPS = 5.0
MAX_RANGE_M = 5000.0
MAX_ALT_M = 500.0
MAX_DURATION_S = 86400.0


class _Model(BaseModel):
    model_config = ConfigDict(strict=True, extra="forbid", allow_inf_nan=False, frozen=True)


# --- spreads: a number or [min, max] -------------------------------------------------------------


class Spread(tuple):
    """``(lo, hi)``; ``lo == hi`` for a fixed value. Drawn with ``rng.uniform(lo, hi)``."""

    @property
    def lo(self) -> float:
        return self[0]

    @property
    def hi(self) -> float:
        return self[1]

    @property
    def fixed(self) -> bool:
        return self[0] == self[1]

    def draw(self, rng: Any) -> float:
        return self[0] if self.fixed else float(rng.uniform(self[0], self[1]))

    @classmethod
    def __get_pydantic_core_schema__(cls, source: Any, handler: GetCoreSchemaHandler) -> core_schema.CoreSchema:
        return core_schema.no_info_plain_validator_function(
            _to_spread, serialization=core_schema.plain_serializer_function_ser_schema(
                _serialise_spread))


def _serialise_spread(s: Any) -> Any:
    if not isinstance(s, tuple):
        return s  # a word such as face_intruder, in a union with a spread
    return s[0] if s[0] == s[1] else [s[0], s[1]]


def _number(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"expected a number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"expected a finite number, got {value!r}")
    return float(value)


def _to_spread(value: Any) -> Spread:
    if isinstance(value, Spread):
        return value
    if isinstance(value, (list, tuple)):
        if len(value) != 2:
            raise ValueError(f"expected a number or a [min, max] pair, got a list of {len(value)}")
        lo, hi = _number(value[0]), _number(value[1])
        if lo > hi:
            raise ValueError(f"[min, max] has min {lo:g} > max {hi:g}")
        return Spread((lo, hi))
    v = _number(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None
    if v is None:
        raise ValueError(f"expected a number or a [min, max] pair, got {value!r}")
    return Spread((v, v))


def _bounded(name: str, *, gt: float | None = None, ge: float | None = None, le: float | None = None,
             unit: str = "", note: str = ""):
    def check(s: Spread) -> Spread:
        for v in (s.lo, s.hi):
            if gt is not None and not v > gt:
                raise ValueError(f"{name} must be > {gt:g}{unit}, got {v:g}{unit}{note}")
            if ge is not None and not v >= ge:
                raise ValueError(f"{name} must be >= {ge:g}{unit}, got {v:g}{unit}{note}")
            if le is not None and not v <= le:
                raise ValueError(f"{name} {v:g}{unit} is absurd (at most {le:g}{unit})")
        return s

    return AfterValidator(check)


SpreadValue = Annotated[Spread, BeforeValidator(_to_spread)]
Speed = Annotated[Spread, BeforeValidator(_to_spread),
                  _bounded("speed", gt=0.0, le=MAX_SPEED_MPS, unit=" m/s")]
HorizontalMetres = Annotated[Spread, BeforeValidator(_to_spread),
                             _bounded("distance", ge=-MAX_RANGE_M, le=MAX_RANGE_M, unit=" m")]
Altitude = Annotated[Spread, BeforeValidator(_to_spread),
                     _bounded("altitude above home", ge=0.0, le=MAX_ALT_M,
                              unit=" m", note=" (0 is the ground at home: below ground)")]
Angle = Annotated[Spread, BeforeValidator(_to_spread), _bounded("angle", ge=-720.0, le=720.0, unit=" deg")]

Duration = Annotated[float, Field(gt=0.0, le=MAX_DURATION_S)]
Metres = Annotated[float, Field(ge=-MAX_RANGE_M, le=MAX_RANGE_M)]
Heading = Annotated[float, Field(ge=-360.0, le=360.0)]


def _count_or_forever(value: Any) -> int | str:
    if value == "forever" and isinstance(value, str):
        return value
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"expected a whole number of repeats or 'forever', got {value!r}")
    if not 1 <= value <= 100000:
        raise ValueError(f"repeat count must be 1..100000, got {value}")
    return value


Count = Annotated[Union[int, str], BeforeValidator(_count_or_forever)]


# --- start poses ---------------------------------------------------------------------------------

FaceIntruder = Literal["face_intruder"]
AwayFromChaser = Literal["away_from_chaser"]


def _yaw_or(*words: str):
    def parse(value: Any) -> Spread | str:
        if isinstance(value, str):
            if value in words:
                return value
            raise ValueError(f"expected degrees, [min, max] or one of {', '.join(words)}; got {value!r}")
        return _to_spread(value)

    return BeforeValidator(parse)


class ChaserStart(_Model):
    """Where the chaser starts, in the home frame."""

    north: HorizontalMetres = Spread((0.0, 0.0))
    east: HorizontalMetres = Spread((0.0, 0.0))
    alt: Altitude = Spread((10.0, 10.0))
    # face_intruder: turn the chaser's nose (its camera) to the intruder, so it starts seeing it.
    yaw_deg: Annotated[Union[Spread, str], _yaw_or("face_intruder")] = "face_intruder"
    airborne: bool = True

    @model_validator(mode="after")
    def _ground_start(self) -> "ChaserStart":
        if not self.airborne and self.alt != (0.0, 0.0):
            raise ValueError("a chaser that starts on the ground (airborne: false) needs alt: 0")
        return self


class IntruderStartHome(_Model):
    """The intruder's start in the home frame (``relative_to: home``, the default)."""

    relative_to: Literal["home"] = "home"
    north: HorizontalMetres = Spread((0.0, 0.0))
    east: HorizontalMetres = Spread((0.0, 0.0))
    alt: Altitude = Spread((10.0, 10.0))
    # away_from_chaser: point the intruder's nose (and so its default leg heading) away from the chaser.
    yaw_deg: Annotated[Union[Spread, str], _yaw_or("away_from_chaser")] = Spread((0.0, 0.0))


class IntruderStartRelative(_Model):
    """The intruder's start in front of the chaser's camera (``relative_to: chaser``).

    ``forward``/``right``/``up`` are metres along the chaser's heading (yaw only, so level), to its
    right and up; ``yaw_deg`` is relative to the chaser's yaw (0: both face the same way, the intruder
    flies away from the camera). A chaser ``yaw_deg: face_intruder`` means heading north here.
    """

    relative_to: Literal["chaser"]
    forward: Annotated[Spread, BeforeValidator(_to_spread),
                       _bounded("forward distance", ge=0.0, le=MAX_RANGE_M, unit=" m")] = Spread((8.0, 8.0))
    right: HorizontalMetres = Spread((0.0, 0.0))
    up: Annotated[Spread, BeforeValidator(_to_spread),
                  _bounded("height offset", ge=-MAX_ALT_M, le=MAX_ALT_M, unit=" m")] = Spread((0.0, 0.0))
    yaw_deg: Angle = Spread((0.0, 0.0))


def _intruder_frame(value: Any) -> str:
    frame = value.get("relative_to", "home") if isinstance(value, dict) else getattr(value, "relative_to", "home")
    return {"home": "home-frame", "chaser": "chaser-frame"}.get(frame, "home-frame")


IntruderStart = Annotated[
    Union[Annotated[IntruderStartHome, Tag("home-frame")], Annotated[IntruderStartRelative, Tag("chaser-frame")]],
    Discriminator(_intruder_frame),
]


class Start(_Model):
    """Both start poses plus rejection-sampling constraints on the pair (drawn with the seed).

    The draw is repeated until the pair is at least ``min_separation_m`` apart, at most
    ``max_separation_m`` apart, and the intruder within ``max_elevation_deg`` of the chaser's horizon
    (with the chaser's default ``face_intruder`` yaw that puts it inside the camera's view).
    """

    chaser: ChaserStart = ChaserStart()
    intruder: IntruderStart = IntruderStartRelative(relative_to="chaser")
    min_separation_m: Annotated[float, Field(ge=0.0, le=1000.0)] = 2.0
    max_separation_m: Annotated[float, Field(gt=0.0, le=10000.0)] | None = None
    max_elevation_deg: Annotated[float, Field(gt=0.0, le=90.0)] | None = None

    @model_validator(mode="after")
    def _separation(self) -> "Start":
        if self.max_separation_m is not None and self.max_separation_m < self.min_separation_m:
            raise ValueError(f"max_separation_m {self.max_separation_m:g} < min_separation_m "
                             f"{self.min_separation_m:g}")
        return self


# --- legs ----------------------------------------------------------------------------------------


class _Leg(_Model):
    # Fixed heading during the leg; None (the default) lets the intruder face its travel.
    yaw_deg: Heading | None = None


class GotoLeg(_Leg):
    """Fly a straight line to ``north``/``east`` at ``alt`` (m above home) or ``down`` (NED)."""

    type: Literal["goto"]
    north: Metres
    east: Metres
    alt: Annotated[float, Field(le=MAX_ALT_M)] | None = None
    down: Annotated[float, Field(ge=-MAX_ALT_M)] | None = None
    speed_mps: Speed | None = None  # None: the mission's intruder_speed_mps
    stop: bool = False  # come to rest at the waypoint (otherwise the corner is rounded at speed)

    @model_validator(mode="after")
    def _height(self) -> "GotoLeg":
        if (self.alt is None) == (self.down is None):
            raise ValueError("give exactly one of alt (m above home) or down (m, NED)")
        return self

    @field_validator("alt")
    @classmethod
    def _alt_above_ground(cls, v: float | None) -> float | None:
        if v is not None and v < 0:
            raise ValueError(f"waypoint below ground: alt {v:g} m above home")
        return v

    @field_validator("down")
    @classmethod
    def _down_above_ground(cls, v: float | None) -> float | None:
        if v is not None and v > 0:
            raise ValueError(f"waypoint below ground: down {v:g} m (NED, positive is below home)")
        return v

    @property
    def altitude_m(self) -> float:
        return self.alt if self.alt is not None else -float(self.down)


class VelocityLeg(_Leg):
    """Fly a constant velocity for ``duration_s``: either ``velocity_ned`` or speed/heading/climb."""

    type: Literal["velocity"]
    duration_s: Duration
    velocity_ned: list[float] | None = None
    speed_mps: Speed | None = None  # horizontal speed (with heading_deg)
    heading_deg: Heading | None = None  # None: keep the current heading
    climb_mps: Annotated[float, Field(ge=-MAX_VERTICAL_SPEED_MPS, le=MAX_VERTICAL_SPEED_MPS)] = 0.0

    @field_validator("velocity_ned")
    @classmethod
    def _velocity(cls, v: list[float] | None) -> list[float] | None:
        if v is None:
            return v
        if len(v) != 3:
            raise ValueError(f"velocity_ned needs 3 numbers [north, east, down], got {len(v)}")
        speed = math.hypot(*v)
        if speed <= 0:
            raise ValueError("velocity_ned is zero: use a hover leg")
        if speed > MAX_SPEED_MPS:
            raise ValueError(f"speed {speed:g} m/s is absurd (at most {MAX_SPEED_MPS:g} m/s)")
        if abs(v[2]) > MAX_VERTICAL_SPEED_MPS:
            raise ValueError(f"vertical speed {abs(v[2]):g} m/s is absurd (at most {MAX_VERTICAL_SPEED_MPS:g})")
        return v

    @model_validator(mode="after")
    def _one_form(self) -> "VelocityLeg":
        if self.velocity_ned is not None and (self.speed_mps is not None or self.heading_deg is not None
                                              or self.climb_mps != 0.0):
            raise ValueError("give velocity_ned, or speed_mps/heading_deg/climb_mps, not both")
        return self


class HoverLeg(_Leg):
    type: Literal["hover"]
    duration_s: Duration


Direction = Literal["cw", "ccw"]  # seen from above; cw turns right


class CircleLeg(_Leg):
    """Circle entered tangentially: the centre lies ``radius_m`` to the right (cw) or left (ccw)."""

    type: Literal["circle"]
    radius_m: Annotated[float, Field(ge=2.0, le=1000.0)]
    speed_mps: Speed | None = None
    direction: Direction = "cw"
    turns: Annotated[float, Field(gt=0.0, le=1000.0)] = 1.0


class FigureEightLeg(_Leg):
    """Two tangent circles of ``radius_m`` flown in turn, crossing at the leg's start point."""

    type: Literal["figure_eight"]
    radius_m: Annotated[float, Field(ge=2.0, le=1000.0)]
    speed_mps: Speed | None = None
    first_turn: Direction = "cw"
    loops: Annotated[int, Field(ge=1, le=1000)] = 1


class ZigzagLeg(_Leg):
    """Straight legs alternately ``angle_deg`` right and left of ``heading_deg`` (first and last half)."""

    type: Literal["zigzag"]
    heading_deg: Heading | None = None  # None: the current heading
    leg_length_m: Annotated[float, Field(ge=2.0, le=2000.0)]
    angle_deg: Annotated[float, Field(gt=0.0, lt=85.0)]
    speed_mps: Speed | None = None
    count: Annotated[int, Field(ge=1, le=10000)] = 6


class ClimbLeg(_Leg):
    """Climb (or dive, with a negative change) at ``climb_speed_mps``, optionally moving forward."""

    type: Literal["climb"]
    altitude_change_m: Annotated[float, Field(ge=-MAX_ALT_M, le=MAX_ALT_M)] | None = None
    to_alt_m: Annotated[float, Field(le=MAX_ALT_M)] | None = None
    climb_speed_mps: Annotated[float, Field(gt=0.0, le=MAX_VERTICAL_SPEED_MPS)] = 1.0
    speed_mps: Annotated[float, Field(ge=0.0, le=MAX_SPEED_MPS)] = 0.0  # horizontal, along the heading
    heading_deg: Heading | None = None

    @model_validator(mode="after")
    def _target(self) -> "ClimbLeg":
        if (self.altitude_change_m is None) == (self.to_alt_m is None):
            raise ValueError("give exactly one of altitude_change_m or to_alt_m")
        if self.altitude_change_m == 0.0:
            raise ValueError("altitude_change_m is 0: use a hover or velocity leg")
        return self

    @field_validator("to_alt_m")
    @classmethod
    def _above_ground(cls, v: float | None) -> float | None:
        if v is not None and v < 0:
            raise ValueError(f"target below ground: to_alt_m {v:g} m above home")
        return v


class RandomWalkLeg(_Leg):
    """A seeded random polyline: steps of ``step_m``, turns up to ``max_turn_deg``, heights in ``alt_m``,
    kept within ``radius_m`` of the walk's start. ``seed`` fixes the walk whatever the episode seed."""

    type: Literal["random_walk"]
    duration_s: Duration
    speed_mps: Speed | None = None
    step_m: Annotated[Spread, BeforeValidator(_to_spread),
                      _bounded("step", ge=2.0, le=2000.0, unit=" m")] = Spread((10.0, 30.0))
    max_turn_deg: Annotated[float, Field(gt=0.0, le=180.0)] = 60.0
    alt_m: Altitude = Spread((8.0, 20.0))
    radius_m: Annotated[float, Field(ge=5.0, le=MAX_RANGE_M)] = 100.0
    seed: Annotated[int, Field(ge=0)] | None = None
    # Keep this far (m) from the trees of the scene the camera draws, turning round or climbing over
    # them as a drone must; null flies straight through (the walk before 2026-12-18). Without a
    # camera there is no scene, so no trees to clear.
    tree_clearance_m: Annotated[float, Field(ge=0.0, le=50.0)] | None = 2.0


class RouteLeg(_Leg):
    """Fly a QGC WPL 110 ``.waypoints`` file (path relative to the mission file).

    ``origin: file_home`` flies the route's offsets from its own home (seq 0) about the simulator's
    home, so a route planned anywhere works; ``sim_home`` converts its lat/lon about the simulator's
    home (for a route planned at that site).
    """

    type: Literal["route"]
    file: Annotated[str, Field(min_length=1)]
    speed_mps: Speed | None = None  # until the file's DO_CHANGE_SPEED
    origin: Literal["file_home", "sim_home"] = "file_home"
    _route: Any = PrivateAttr(default=None)  # the parsed WaypointRoute, set by the loader

    @property
    def route(self) -> Any:
        return self._route


class RepeatLeg(_Model):
    """Fly ``legs`` ``count`` times, or ``forever`` (until the mission's duration ends)."""

    type: Literal["repeat"]
    count: Count = 1
    legs: Annotated[list["Leg"], Field(min_length=1)]


Leg = Annotated[
    Union[GotoLeg, VelocityLeg, HoverLeg, CircleLeg, FigureEightLeg, ZigzagLeg, ClimbLeg, RandomWalkLeg,
          RouteLeg, RepeatLeg],
    Field(discriminator="type"),
]
RepeatLeg.model_rebuild()


# --- evasion -------------------------------------------------------------------------------------


class _Evasion(_Model):
    within_m: Annotated[float, Field(gt=0.0, le=500.0)]  # trigger: chaser closer than this
    duration_s: Annotated[float, Field(gt=0.0, le=600.0)] = 3.0
    cooldown_s: Annotated[float, Field(ge=0.0, le=3600.0)] = 5.0  # after the action, before it may fire again


class SprintRule(_Evasion):
    """Speed along the path up by ``speed_factor`` (capped by dynamics.max_speed_mps)."""

    action: Literal["sprint"]
    speed_factor: Annotated[float, Field(gt=1.0, le=4.0)] = 1.5


class JinkRule(_Evasion):
    """Side-step ``offset_m`` across the chaser's line of sight, hold it, and come back."""

    action: Literal["jink"]
    offset_m: Annotated[float, Field(gt=0.0, le=50.0)] = 4.0
    side: Literal["left", "right", "random", "alternate"] = "random"


EvasionRule = Annotated[Union[SprintRule, JinkRule], Field(discriminator="action")]


# --- world and mission ---------------------------------------------------------------------------


class WindSpec(_Model):
    """Steady wind plus gusts, as ``flightsim.wind.WindConfig`` takes them (the world's seed draws the gusts).

    ``from_deg``: where the wind blows from, degrees clockwise from north (SIM_WIND_DIR).
    ``gust_mps``: RMS of each horizontal gust component; ``gust_time_scale_s``: their correlation time.
    """

    speed_mps: Annotated[Spread, BeforeValidator(_to_spread),
                         _bounded("wind speed", ge=0.0, le=30.0, unit=" m/s")] = Spread((0.0, 0.0))
    from_deg: Angle = Spread((0.0, 0.0))
    gust_mps: Annotated[Spread, BeforeValidator(_to_spread),
                        _bounded("gust speed", ge=0.0, le=10.0, unit=" m/s")] = Spread((0.0, 0.0))
    gust_time_scale_s: Annotated[float, Field(gt=0.0, le=60.0)] = 2.0
    vertical_mps: Annotated[float, Field(ge=-5.0, le=5.0)] = 0.0  # steady updraft, positive up


def _trigger(value: Any) -> Any:
    return {"when": value} if isinstance(value, str) else value


class Trigger(_Model):
    """When the mission clock starts; the intruder holds its start pose until then."""

    when: Literal["immediate", "chaser_airborne"] = "immediate"
    altitude_m: Annotated[float, Field(ge=0.0, le=MAX_ALT_M)] = 2.0  # chaser_airborne: above home
    delay_s: Annotated[float, Field(ge=0.0, le=3600.0)] = 0.0
    timeout_s: Annotated[float, Field(gt=0.0, le=MAX_DURATION_S)] | None = None  # start anyway after this


class Dynamics(_Model):
    """Limits the reference path is planned within (below the autopilot's WPNAV_ACCEL 2.5 m/s^2)."""

    accel_mps2: Annotated[float, Field(gt=0.1, le=5.0)] = 1.5  # along the path
    lateral_accel_mps2: Annotated[float, Field(gt=0.1, le=5.0)] = 1.5  # in turns: sets corner radii
    max_climb_mps: Annotated[float, Field(gt=0.0, le=MAX_VERTICAL_SPEED_MPS)] = 2.0  # WPNAV_SPEED_UP 2.5
    max_descent_mps: Annotated[float, Field(gt=0.0, le=MAX_VERTICAL_SPEED_MPS)] = 1.2  # WPNAV_SPEED_DN 1.5
    max_speed_mps: Annotated[float, Field(gt=0.0, le=MAX_SPEED_MPS)] = 12.0  # caps sprints too


class Mission(_Model):
    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]+$", max_length=64)]
    description: str = ""
    duration_s: Duration
    seed: Annotated[int, Field(ge=0)] | None = None  # used when the player is given no seed
    intruder_speed_mps: Speed = Spread((3.0, 3.0))  # legs without speed_mps; drawn once per episode
    trigger: Annotated[Trigger, BeforeValidator(_trigger)] = Trigger()
    start: Start = Start()
    dynamics: Dynamics = Dynamics()
    legs: Annotated[list[Leg], Field(min_length=1)]
    evasion: list[EvasionRule] = []
    wind: WindSpec = WindSpec()
    _source: Path | None = PrivateAttr(default=None)

    @property
    def source(self) -> Path | None:
        """The file this mission was loaded from (None when built in code)."""
        return self._source
