"""``chase sitl``: the JSBSim world, one autopilot per vehicle, and their MAVLink endpoint.

Ports as ArduPilot SITL with ``-I N``: TCP server 5760+10N (SERIAL0), UDP sent to
127.0.0.1:14550+10N (what sim_vehicle.py's MAVProxy ``--out`` gives), extra ``--out`` outputs.

Loop, per physics step (``--rate`` Hz, default 400): step hooks (the mission player), then
``autopilot.update(t)`` -> motor commands -> ``world.step``, then the endpoint sends everything
due at the new simulated time. Sockets are polled between steps.

- Free-running: paced at real time x ``--speedup``.
- ``--lockstep``: time moves only on the world-control CMD_ADVANCE (COMMAND_LONG to sysid 1,
  compid 250, param1 = ms). The span is simulated step by step (incoming MAVLink is still read
  every 10 ms of simulated time), all telemetry due within it is sent, then the COMMAND_ACK
  (result_param2 = simulated ms). World-control commands are executed one after another in arrival
  order; other MAVLink (setpoints, commands) is handled as soon as it is read, also while paused.
  While paused, HEARTBEATs continue once per wall second so that clients can find the vehicles.
- CMD_RESET(seed, airborne) restarts the episode: the world clock returns to 0, both autopilots
  boot afresh (parameters kept), start poses come from the mission (``--mission``) or the defaults.
  Same seed + same commands between advances => the same trajectory, bit for bit.

Hooks: ``Sitl.add_step_hook(hook)`` (``before_step(sitl, t)``) and ``Sitl.endpoint.add(component)``
(e.g. the camera, compid 100; its ``update`` runs after every step, so frames due within a lockstep
span go out before the ack). ``SitlConfig.plugins`` are called with the Sitl once it is built.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import importlib
import logging
import math
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol

import numpy as np

from autopilot_bridge.clock import RealTimePacer, SimClock
from autopilot_bridge.mavlink.dialect import mavlink
from autopilot_bridge.mavlink.endpoint import Endpoint
from autopilot_bridge.mavlink.links import LinkConfig, LinkSet, parse_hostport
from autopilot_bridge.mavlink.tlog import TlogWriter
from autopilot_bridge.mavlink.vehicle import VehicleComponent
from autopilot_bridge.mavlink.world_component import WorldControlComponent, WorldRequest
from autopilot_bridge.parameters import ParameterStore
from flightsim.geodesy import CMAC, GeoPoint
from flightsim.wind import WindConfig
from flightsim.world import VEHICLE_NAMES, World, WorldConfig

log = logging.getLogger(__name__)
M = mavlink

DEFAULT_SYSIDS = {"chaser": 1, "intruder": 2}
DEFAULT_AIRBORNE_DOWN = -10.0  # reset(airborne) without a mission: 10 m above the start point
IDLE_HEARTBEAT_WALL_S = 1.0
SETTLED_MARGIN_S = 2.0  # an airborne start pretends the autopilot booted SIM_EKF_SETTLE + this ago
LOCKSTEP_POLL_S = 0.01  # read sockets every 10 ms of simulated time inside a span
# The camera component (compid 100) lives here; it offers install(sitl, mode, args) and optionally
# add_arguments(parser) for its own options.
CAMERA_MODULE = "autopilot_bridge.mavlink.camera"


@dataclass
class SitlConfig:
    instance: int = 0
    speedup: float = 1.0
    lockstep: bool = False
    home: GeoPoint = CMAC
    out: list[tuple[str, int]] = field(default_factory=list)
    udp_default: bool = True  # UDP to 127.0.0.1:14550+10N
    tcp: bool = True  # TCP server on 5760+10N
    tlog: Path | None = None  # None: <state_dir>/I<N>/sitl.tlog
    no_tlog: bool = False
    state_dir: Path = Path("sitl-state")
    wipe: bool = False
    defaults: Path | None = None
    rate_hz: float = 400.0
    bind_all: bool = False
    wait_tcp: bool = False
    mission: Path | None = None
    seed: int = 0
    camera: str = "off"  # off | frames | tracker: handed to CAMERA_MODULE.install(sitl, mode, args)
    wind: tuple[float, float] | None = None  # steady wind (speed m/s, from-direction deg)
    plugins: list[Callable[["Sitl"], None]] = field(default_factory=list)

    @property
    def instance_dir(self) -> Path:
        return Path(self.state_dir) / f"I{self.instance}"


class StepHook(Protocol):
    def before_step(self, sitl: "Sitl", t: float) -> None: ...

    def on_reset(self, sitl: "Sitl", seed: int) -> None: ...


def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _forget_listeners(store: ParameterStore, owner: Any) -> None:
    """Drop the parameter listeners a discarded autopilot registered (bound methods of ``owner``),
    so thousands of episode resets do not pile up dead listeners."""
    listeners = getattr(store, "_listeners", None)  # ParameterStore has no public remove yet
    if isinstance(listeners, list):
        listeners[:] = [l for l in listeners if getattr(l, "__self__", None) is not owner]


def _default_autopilot_factory(vehicle: Any, params: ParameterStore, home: GeoPoint, name: str,
                               boot_time_s: float = 0.0) -> Any:
    from autopilot_bridge.autopilot import Autopilot

    return Autopilot(vehicle, params, home, name, boot_time_s=boot_time_s)


class Sitl:
    """One simulated world with its MAVLink endpoint; ``run(stop_event)`` is the loop."""

    def __init__(self, config: SitlConfig, *, autopilot_factory: Callable[..., Any] | None = None) -> None:
        self.config = cfg = config
        self.lockstep = cfg.lockstep
        self._factory = autopilot_factory or _default_autopilot_factory
        self.clock = SimClock()
        yaw0 = _wrap_pi(math.radians(cfg.home.heading_deg))
        wind = WindConfig() if cfg.wind is None else WindConfig(speed_mps=cfg.wind[0], direction_deg=cfg.wind[1])
        self.world = World(WorldConfig(home=cfg.home, physics_hz=cfg.rate_hz, seed=cfg.seed, wind=wind,
                                       chaser_start=(0.0, 0.0, yaw0), intruder_start=(5.0, 0.0, yaw0)))
        self.params = self._load_params()
        self.autopilots: dict[str, Any] = {}
        self._boot_autopilots()

        inst_dir = cfg.instance_dir
        tlog = None
        if not cfg.no_tlog:
            tlog = TlogWriter(cfg.tlog if cfg.tlog is not None else inst_dir / "sitl.tlog")
        links = LinkSet(LinkConfig(cfg.instance, 5760 + 10 * cfg.instance if cfg.tcp else 0,
                                   ([("127.0.0.1", 14550 + 10 * cfg.instance)] if cfg.udp_default else []) + list(cfg.out),
                                   cfg.bind_all))
        self.endpoint = Endpoint(links, tlog=tlog, unix_time=self.clock.unix_time)
        comm_errors = lambda: sum(l.stats.rx_errors for l in links.links)  # noqa: E731
        self.vehicles: dict[str, VehicleComponent] = {}
        for name in VEHICLE_NAMES:  # chaser first: its heartbeat must lead every cycle
            vc = VehicleComponent(self.autopilots[name], self.params[name], sysid=self.sysids[name],
                                  origin=cfg.home, unix_time=self.clock.unix_time, comm_errors=comm_errors)
            self.vehicles[name] = vc
            self.endpoint.add(vc)
        self.world_control = WorldControlComponent(self, sysid=self.sysids["chaser"])
        self.endpoint.add(self.world_control)

        self._requests: collections.deque[WorldRequest] = collections.deque()
        self._hooks: list[StepHook] = []
        self._lockstep_ms = 0  # simulated ms requested since the last reset (lockstep)
        self._poll_every = max(1, int(round(LOCKSTEP_POLL_S * cfg.rate_hz)))
        self.player: Any = None
        self.mission: Any = None
        # seed -> the obstacles (the drawn scene's trees) an episode's mission path steers round;
        # set by the camera component, the owner of the scene
        self.obstacles_for: Callable[[int], Any] | None = None
        if cfg.mission is not None:
            from missions.library import resolve
            from missions.loader import load_mission

            self.mission = load_mission(resolve(cfg.mission))  # a path, or a library name ("zigzag")
            self.add_step_hook(MissionDriver())
        self.steps_run = 0
        for plugin in cfg.plugins:
            plugin(self)
        if self.mission is not None:
            self._reset(cfg.seed, airborne=False)

    # --- construction helpers -----------------------------------------------------------------
    def _load_params(self) -> dict[str, ParameterStore]:
        cfg = self.config
        inst = cfg.instance_dir
        if cfg.wipe and inst.exists():
            for f in inst.glob("params*.parm"):
                f.unlink()
        stores: dict[str, ParameterStore] = {}
        self.sysids: dict[str, int] = {}
        for name in VEHICLE_NAMES:
            path = inst / ("params.parm" if name == "chaser" else f"params-{name}.parm")
            store = ParameterStore(save_path=None)
            if cfg.defaults is not None:
                store.load_file(cfg.defaults, persist=False)
            store.set("SYSID_THISMAV", DEFAULT_SYSIDS[name], persist=False)
            if path.exists():
                store.load_file(path, persist=False)
            store.save_path = path
            stores[name] = store
            self.sysids[name] = int(store["SYSID_THISMAV"])
        if len(set(self.sysids.values())) != len(self.sysids):
            log.error("SYSID_THISMAV clash %s: using the defaults", self.sysids)
            self.sysids = dict(DEFAULT_SYSIDS)
        return stores

    def _boot_autopilots(self, *, settled: bool = False) -> None:
        """Fresh autopilots (every internal state new, so a seed replays bit for bit).

        ``settled``: for an airborne episode start the autopilots booted long enough ago that the
        estimator has converged (a vehicle put in the air has a position estimate).
        """
        for name in VEHICLE_NAMES:
            old = self.autopilots.get(name)
            if old is not None:
                _forget_listeners(self.params[name], old)
            boot = 0.0
            if settled:
                boot = -(float(self.params[name]["SIM_EKF_SETTLE"]) + SETTLED_MARGIN_S)
            self.autopilots[name] = self._factory(self.world.vehicles[name], self.params[name], self.config.home,
                                                  name, boot_time_s=boot)

    def add_step_hook(self, hook: StepHook) -> None:
        self._hooks.append(hook)

    # --- WorldController ----------------------------------------------------------------------
    def submit(self, request: WorldRequest) -> None:
        self._requests.append(request)

    def vehicle_sysids(self) -> tuple[int, ...]:
        return tuple(self.sysids.values())

    # --- simulation ---------------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        return self.world.time_s

    def step(self) -> None:
        """One physics step and everything due after it."""
        t = self.world.time_s
        for hook in self._hooks:
            hook.before_step(self, t)
        cmds = {name: ap.update(t) for name, ap in self.autopilots.items()}
        self.world.step(cmds)
        self.steps_run += 1
        self.endpoint.update(self.world.time_s)

    def _execute(self, req: WorldRequest) -> None:
        if req.kind == "advance":
            self._advance(req.advance_ms)
            req.reply(M.MAV_RESULT_ACCEPTED, int(round(self.world.time_s * 1000)) % (2**31))
        elif req.kind == "reset":
            self._reset(req.seed, req.airborne)
            req.reply(M.MAV_RESULT_ACCEPTED, 0)
        elif req.kind == "set_pose":
            self._set_pose(req.sysid, req.ned, math.radians(req.yaw_deg))
            req.reply(M.MAV_RESULT_ACCEPTED, 0)
        self.endpoint.links.flush()

    def _advance(self, ms: int) -> None:
        self._lockstep_ms += ms
        hz = self.config.rate_hz
        target = int(math.floor(self._lockstep_ms * hz / 1000.0 + 1e-9))
        n = 0
        while self.world.steps < target:
            self.step()
            n += 1
            if n % self._poll_every == 0:
                self.endpoint.poll(0.0)

    def _reset(self, seed: int, airborne: bool) -> None:
        """Episode reset: world clock to 0, fresh autopilots, start poses, streams re-based."""
        self.clock.episode_reset(self.world.time_s)
        poses = None
        if self.mission is not None:
            from missions.player import MissionPlayer

            obstacles = self.obstacles_for(seed) if self.obstacles_for is not None else None
            self.player = MissionPlayer(self.mission, seed, home=self.config.home, obstacles=obstacles)
            try:
                wind = self.player.wind_config()
                self.world.config = dataclasses.replace(self.world.config, wind=wind)
            except (TypeError, ValueError, AttributeError) as exc:
                log.warning("mission wind not applied: %s", exc)
            poses = self.player.start_poses()
        # A new World rather than World.reset(): JSBSim's ground settling depends on the previous
        # state at the 1e-9 level, and a replay must be bit-identical. ~6 ms per episode.
        self.world = World(dataclasses.replace(self.world.config, seed=int(seed)))
        self._lockstep_ms = 0
        self._boot_autopilots(settled=airborne)
        for i, name in enumerate(VEHICLE_NAMES):
            if poses is not None:
                pos = tuple(float(v) for v in poses[i].position_ned)
                yaw = float(poses[i].euler[2])
            else:  # the configured start (not read back from the physics: exact inputs replay exactly)
                north, east, yaw = (self.world.config.chaser_start if name == "chaser"
                                    else self.world.config.intruder_start)
                pos = (float(north), float(east), 0.0)
            if airborne and pos[2] > DEFAULT_AIRBORNE_DOWN / 2:
                pos = (pos[0], pos[1], DEFAULT_AIRBORNE_DOWN)
            self._place(name, pos, yaw, airborne=airborne)
        for name, vc in self.vehicles.items():
            vc.bind(self.autopilots[name])
        for hook in self._hooks:
            on_reset = getattr(hook, "on_reset", None)
            if on_reset is not None:
                on_reset(self, seed)
        self.endpoint.time_reset(self.world.time_s)

    def _place(self, name: str, pos: tuple[float, float, float], yaw: float, *, airborne: bool) -> None:
        """The core's place() resets the physics too: hovering at rest, or on the ground at (n, e)."""
        p = np.array(pos if airborne else (pos[0], pos[1], 0.0), dtype=float)
        self.autopilots[name].place(p, yaw, airborne=airborne)

    def _set_pose(self, sysid: int, ned: tuple[float, float, float], yaw: float) -> None:
        name = next(n for n, s in self.sysids.items() if s == sysid)
        self._place(name, ned, _wrap_pi(yaw), airborne=ned[2] < -0.3)

    # --- loop ---------------------------------------------------------------------------------
    def run(self, stop: threading.Event | None = None, *, max_sim_s: float | None = None) -> None:
        """Run until ``stop`` is set (or ``max_sim_s`` of simulated time in free-running mode)."""
        stop = stop or threading.Event()
        ep = self.endpoint
        if self.config.wait_tcp and self.config.tcp:
            log.info("waiting for a TCP connection on port %d", 5760 + 10 * self.config.instance)
            while not stop.is_set() and not ep.links.has_tcp_client():
                ep.poll(0.1)
        ep.update(self.world.time_s)  # first heartbeats at t = 0
        pacer = RealTimePacer(self.config.speedup)
        pacer.reset(self.world.time_s)
        last_hb_wall = time.monotonic()
        while not stop.is_set():
            if self._requests:
                self._execute(self._requests.popleft())
                pacer.reset(self.world.time_s)
                last_hb_wall = time.monotonic()
                continue
            if self.lockstep:
                ep.poll(0.02)
                ep.update(self.world.time_s)  # no time passes: parameter streaming, texts
                if not self._requests and time.monotonic() - last_hb_wall >= IDLE_HEARTBEAT_WALL_S:
                    last_hb_wall = time.monotonic()
                    ep.send_heartbeats()
                continue
            if max_sim_s is not None and self.world.time_s >= max_sim_s:
                break
            self.step()
            ep.poll(pacer.wait_s(self.world.time_s))

    def close(self) -> None:
        for link in self.endpoint.links.links:
            log.info("link %s: %s", link.name, link.stats)
        log.info("endpoint: %s; %d physics steps, sim time %.1f s", self.endpoint.stats, self.steps_run,
                 self.world.time_s)
        for store in self.params.values():
            try:
                store.save()
            except OSError as exc:
                log.warning("could not save parameters: %s", exc)
        self.endpoint.close()

    @property
    def ports(self) -> dict[str, Any]:
        links = self.endpoint.links
        return {"tcp": links.tcp_address[1] if links.tcp_address else None,
                "udp_out": [l.dest for l in links.links if getattr(l, "dest", None)]}


class MissionDriver:
    """Step hook: feeds the mission player's setpoint to the intruder's GUIDED API each outer loop.

    It drives only while the intruder is armed, airborne and in GUIDED (as a companion computer
    would), so a fresh boot on the ground stays there. While it drives, the intruder (sysid 2) reports
    whether an evasion is running as NAMED_VALUE_INT "EVADING" (0/1): at once when it changes and at
    1 Hz besides, so a ground station or `chase replay` that joins late still learns it.
    """

    EVADING_NAME = "EVADING"
    EVADING_PERIOD_S = 1.0

    def __init__(self) -> None:
        self._evading: bool | None = None
        self._next_report_s = 0.0

    def before_step(self, sitl: Sitl, t: float) -> None:
        player = sitl.player
        ap = sitl.autopilots["intruder"]
        # The position controller reads its target only in the outer loop (50 Hz): a setpoint written
        # on the other physics steps would be overwritten unread (and cost ~30 % of a lockstep step).
        if player is None or not ap.outer_due or not ap.armed or ap.land_complete or not ap.in_guided_mode():
            return
        sp = player.update(t, sitl.world.vehicles["intruder"].state, sitl.world.vehicles["chaser"].state)
        self._report_evading(sitl, t, bool(sp.evading))
        from autopilot_bridge.modes import YawRequest

        yaw = YawRequest("angle", float(sp.yaw_rad)) if sp.yaw_rad is not None else YawRequest()
        g = ap.guided
        acc = np.zeros(3) if sp.accel_ned is None else np.asarray(sp.accel_ned, dtype=float)
        if sp.position_ned is not None and sp.velocity_ned is not None:
            g.set_destination_posvelaccel(np.asarray(sp.position_ned, dtype=float),
                                          np.asarray(sp.velocity_ned, dtype=float), acc, yaw)
        elif sp.velocity_ned is not None:
            g.set_velaccel(np.asarray(sp.velocity_ned, dtype=float), acc, yaw)
        elif sp.position_ned is not None:
            g.set_destination(np.asarray(sp.position_ned, dtype=float), yaw)

    def _report_evading(self, sitl: Sitl, t: float, evading: bool) -> None:
        if evading == self._evading and t < self._next_report_s:
            return
        self._evading, self._next_report_s = evading, t + self.EVADING_PERIOD_S
        vc = sitl.vehicles["intruder"]
        vc.send(mavlink.MAVLink_named_value_int_message(vc.view.boot_ms(t), self.EVADING_NAME.encode(), int(evading)))

    def on_reset(self, sitl: Sitl, seed: int) -> None:
        self._evading, self._next_report_s = None, 0.0


# --- CLI ----------------------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("-I", "--instance", type=int, default=0, help="instance N: every port +10*N (default 0)")
    p.add_argument("--speedup", "-s", type=float, default=1.0, help="free-running speed, x real time (default 1)")
    p.add_argument("--lockstep", action="store_true",
                   help="advance only on world-control CMD_ADVANCE (sysid 1, compid 250)")
    p.add_argument("--home", type=GeoPoint.parse, default=CMAC, metavar="LAT,LON,ALT,HDG",
                   help="home location (default CMAC -35.363261,149.165230,584,353)")
    p.add_argument("--out", action="append", type=parse_hostport, default=[], metavar="HOST:PORT",
                   help="extra UDP output (repeatable)")
    p.add_argument("--no-udp", action="store_true", help="no default UDP output to 127.0.0.1:14550+10N")
    p.add_argument("--no-tcp", action="store_true", help="no TCP server on 5760+10N")
    p.add_argument("--tlog", type=Path, default=None, help="telemetry log path (default STATE_DIR/I<N>/sitl.tlog)")
    p.add_argument("--no-tlog", action="store_true", help="write no telemetry log")
    p.add_argument("--state-dir", type=Path, default=Path("sitl-state"),
                   help="where each instance keeps its parameters (default ./sitl-state)")
    p.add_argument("-w", "--wipe", action="store_true", help="forget saved parameters (SITL's -w)")
    p.add_argument("--defaults", type=Path, default=None, help="parameter defaults file (NAME VALUE lines)")
    p.add_argument("--rate", type=float, default=400.0, metavar="HZ", help="physics rate (default 400)")
    p.add_argument("--bind-all", action="store_true", help="listen on every interface, not only loopback")
    p.add_argument("--wait-tcp", action="store_true", help="block at boot until a TCP client connects (SITL's wait)")
    p.add_argument("--mission", type=Path, default=None, help="intruder mission file (missions/ YAML)")
    p.add_argument("--seed", type=int, default=0, help="episode seed at boot")
    p.add_argument("--wind", type=_parse_wind, default=None, metavar="SPEED[,DIR]",
                   help="steady wind: m/s and the direction it blows from, degrees (default none)")
    p.add_argument("--camera", choices=("off", "frames", "tracker"), default="off",
                   help="camera component compid 100: JPEG frames, on-board tracker messages, or none")
    try:
        cam = importlib.import_module(CAMERA_MODULE)
    except ModuleNotFoundError as exc:
        if exc.name != CAMERA_MODULE:
            raise
    else:
        if hasattr(cam, "add_arguments"):
            cam.add_arguments(p)


def _parse_wind(text: str) -> tuple[float, float]:
    parts = [float(x) for x in text.split(",")]
    if len(parts) not in (1, 2) or not all(math.isfinite(x) for x in parts) or not 0 <= parts[0] <= 40:
        raise argparse.ArgumentTypeError(f"wind must be SPEED[,DIR] with 0 <= SPEED <= 40, got {text!r}")
    return parts[0], (parts[1] if len(parts) == 2 else 0.0) % 360.0


def install_camera(sitl: "Sitl", mode: str, args: argparse.Namespace | None = None) -> None:
    """Plugin: add the camera component (CAMERA_MODULE.install) unless ``mode`` is off."""
    if mode == "off":
        return
    try:
        cam = importlib.import_module(CAMERA_MODULE)
    except ModuleNotFoundError as exc:
        raise SystemExit(f"--camera {mode}: the camera component ({CAMERA_MODULE}) is not available") from exc
    cam.install(sitl, mode, args)


def config_from_args(args: argparse.Namespace) -> SitlConfig:
    return SitlConfig(instance=args.instance, speedup=args.speedup, lockstep=args.lockstep, home=args.home,
                      out=list(args.out), udp_default=not args.no_udp, tcp=not args.no_tcp, tlog=args.tlog,
                      no_tlog=args.no_tlog, state_dir=args.state_dir, wipe=args.wipe, defaults=args.defaults,
                      rate_hz=args.rate, bind_all=args.bind_all, wait_tcp=args.wait_tcp, mission=args.mission,
                      seed=args.seed, camera=args.camera, wind=args.wind,
                      plugins=[lambda sitl: install_camera(sitl, args.camera, args)])


def run(args: argparse.Namespace) -> int:
    from missions.errors import MissionError
    from autopilot_bridge.parameters import ParameterError

    cfg = config_from_args(args)
    try:
        if cfg.mission is not None:  # validated before any socket or file is opened
            from missions.library import resolve
            from missions.loader import load_mission

            load_mission(resolve(cfg.mission))
        sitl = Sitl(cfg)
    except (MissionError, ParameterError, OSError) as exc:  # bad input: a clear error before anything starts
        log.error("chase sitl: %s", exc)
        return 2
    stop = threading.Event()

    def _stop(signum: int, _frame: Any) -> None:
        log.info("signal %d: stopping", signum)
        stop.set()

    old = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)}
    ports = sitl.ports
    log.info("chase sitl -I %d: TCP %s, UDP out %s, %s", cfg.instance, ports["tcp"], ports["udp_out"],
             "lockstep" if cfg.lockstep else f"{cfg.speedup:g}x real time")
    try:
        sitl.run(stop)
    finally:
        sitl.close()
        for s, h in old.items():
            signal.signal(s, h)
    return 0
