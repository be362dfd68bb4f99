"""The chaser's MAVLink camera component (sysid 1, compid 100 = MAV_COMP_ID_CAMERA).

What a MAVLink camera does, per the camera and image-transmission protocols:
- HEARTBEAT as MAV_TYPE_CAMERA with MAV_AUTOPILOT_INVALID, so ground stations list it as a camera
  and never mistake it for the vehicle;
- CAMERA_INFORMATION (and VIDEO_STREAM_INFORMATION / CAMERA_SETTINGS) on MAV_CMD_REQUEST_MESSAGE or
  the older MAV_CMD_REQUEST_CAMERA_INFORMATION;
- frames over the image transmission protocol: a DATA_TRANSMISSION_HANDSHAKE {type JPEG, quality}
  subscribes the link it came on; every frame (at ``fps`` in simulated time) is a CAMERA_IMAGE_CAPTURED
  {time_boot_ms, image_index}, a handshake {JPEG, size, width, height, packets, payload 253, quality}
  and its ENCAPSULATED_DATA packets; a zeroed handshake unsubscribes;
- an onboard tracker (``mode="tracker"``): CAMERA_TRACKING_IMAGE_STATUS with the normalised box at
  the frame rate, from ground truth through :mod:`autopilot_bridge.tracker_model`.

Everything is sent from :meth:`update`, which the endpoint calls after each physics step, so in
lockstep a span's frames are out before the span's COMMAND_ACK.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np

from autopilot_bridge.mavlink.component import Component
from autopilot_bridge.mavlink.dialect import MAVLinkMessage, mavlink
from autopilot_bridge.mavlink.view import euler_to_quaternion
from autopilot_bridge.tracker_model import TrackerModel, track
from flightsim.render.camera import CameraConfig
from flightsim.render.frames import body_to_world
from flightsim.render.intruder import hull_points, mesh_edges, quad_soup
from flightsim.render.line_of_sight import CrownOcclusion, outline_points
from flightsim.render.obstacles import TreeObstacles
from flightsim.render.scene import SceneConfig, Trees, build_scene
from flightsim.render.truth import IntruderProjector, TruthBox
from flightsim.state import Pose

if TYPE_CHECKING:
    from autopilot_bridge.mavlink.links import Link

log = logging.getLogger(__name__)

CAMERA_COMPID = mavlink.MAV_COMP_ID_CAMERA  # 100
PAYLOAD = 253  # ENCAPSULATED_DATA.data length
IMG_JPEG = mavlink.MAVLINK_DATA_STREAM_IMG_JPEG
CAMERA_MODES = ("off", "frames", "tracker")

# A frame larger than this cannot be described: packets is a uint16 and size a uint32, but a
# 64k-packet image would flood the link; 1 MB covers 1280x960 at quality 100.
MAX_FRAME_BYTES = 1_000_000


@dataclass
class CameraComponentConfig:
    """The simulated camera: what it renders, how often, and what its tracker reports."""

    mode: str = "off"  # "off" | "frames" | "tracker"
    camera: CameraConfig = field(default_factory=CameraConfig)
    scene_seed: int = 0
    vary_scene_on_reset: bool = False  # rebuild the scene from each episode's seed (costs ~0.1-1 s)
    tracker: TrackerModel = field(default_factory=TrackerModel)
    # The tracker misses an intruder the scene's tree crowns hide (``flightsim.render.line_of_sight``,
    # the same trees the frames draw); off: it sees through them, as the projected truth does.
    tracker_occlusion: bool = False
    vendor: str = "chase-sitl"
    model: str = "SimCam 320"

    def __post_init__(self) -> None:
        if self.mode not in CAMERA_MODES:
            raise ValueError(f"camera mode must be one of {CAMERA_MODES}, got {self.mode!r}")


PoseSource = Callable[[], tuple[Pose, Pose]]  # () -> (chaser pose, intruder pose) now


class CameraComponent(Component):
    """The camera on the chaser: frames and/or tracker reports in simulated time."""

    accepts_broadcast = True  # the handshake has no target fields; commands need compid 100 (below)

    def __init__(self, config: CameraComponentConfig, poses: PoseSource, *, sysid: int = 1,
                 boot_time_s: float = 0.0) -> None:
        super().__init__(sysid=sysid, compid=CAMERA_COMPID)
        self.config = config
        self._poses = poses
        self._boot_s = boot_time_s
        self._subscribers: dict[int, tuple["Link", int]] = {}  # link index -> (link, jpeg quality)
        self._tracker_interval_s: float | None = (1.0 / config.camera.fps) if config.mode == "tracker" else None
        self._next_frame_s = 0.0
        self._next_tracker_s = 0.0
        self.image_index = 0
        self.frames_sent = 0
        self.rejected_handshakes = 0
        self._rng = np.random.default_rng(config.scene_seed)
        self._renderer = None  # built on the first frame request: EGL set-up costs ~0.5 s
        self.last_frame = None  # the last RenderedFrame sent (for tests and the replay's video)
        self._scene_seed = config.scene_seed
        quad = quad_soup()
        points = hull_points(quad)
        self._projector = IntruderProjector(points, mesh_edges(quad, points))
        self._outline_body = outline_points(points)
        self._crowns: CrownOcclusion | None = None  # built on the first tracker report that needs it
        self._obstacles: tuple[int, TreeObstacles] | None = None  # (scene seed, its trees as obstacles)
        self._trees: tuple[int, Trees] | None = None  # (scene seed, its trees): one scene build for both

    # --- identity ---------------------------------------------------------------------------
    def heartbeat(self) -> MAVLinkMessage:
        return mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_CAMERA, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE, 3)

    def _time_boot_ms(self, now_s: float) -> int:
        return int(max(0.0, now_s - self._boot_s) * 1000) & 0xFFFFFFFF

    def camera_information(self, now_s: float) -> MAVLinkMessage:
        c = self.config.camera
        sensor_w = 6.17  # mm, a 1/2.3" sensor; focal length follows from the field of view
        focal = sensor_w / (2 * math.tan(math.radians(c.hfov_deg) / 2))
        flags = (mavlink.CAMERA_CAP_FLAGS_CAPTURE_IMAGE
                 | (mavlink.CAMERA_CAP_FLAGS_HAS_TRACKING_RECTANGLE if self.config.mode == "tracker" else 0))
        return mavlink.MAVLink_camera_information_message(
            self._time_boot_ms(now_s), _padded(self.config.vendor, 32), _padded(self.config.model, 32),
            0x01000000, focal, sensor_w, sensor_w * c.height / c.width, c.width, c.height, 0, flags, 0, b"", 0, 0)

    def video_stream_information(self) -> MAVLinkMessage:
        c = self.config.camera
        return mavlink.MAVLink_video_stream_information_message(
            1, 1, mavlink.VIDEO_STREAM_TYPE_MPEG_TS, 0, float(c.fps), c.width, c.height, 0, 0,
            int(round(c.hfov_deg)), b"mavlink-image-transmission", b"", 0, 0)

    # --- incoming ---------------------------------------------------------------------------
    def handle_message(self, msg: MAVLinkMessage, link: "Link", now_s: float) -> None:
        mtype = msg.get_type()
        if mtype == "DATA_TRANSMISSION_HANDSHAKE":
            self._on_handshake(msg, link)
        elif mtype in ("COMMAND_LONG", "COMMAND_INT") and getattr(msg, "target_component", 0) == self.compid:
            self._on_command(msg, link, now_s)

    def _on_handshake(self, msg: MAVLinkMessage, link: "Link") -> None:
        fields = (msg.type, msg.size, msg.width, msg.height, msg.packets, msg.payload, msg.jpg_quality)
        if not any(fields):
            self._subscribers.pop(link.index, None)
            log.info("camera: link %s stopped the image stream", link.index)
            return
        # A request has the type and quality set and the rest 0 (mavlink image_transmission.md). A
        # handshake describing an image (size/packets set) is a camera's reply, not a request.
        if msg.type != IMG_JPEG or msg.size or msg.packets or msg.payload or self.config.mode == "off":
            self.rejected_handshakes += 1
            return
        quality = int(msg.jpg_quality) if 1 <= msg.jpg_quality <= 100 else self.config.camera.jpeg_quality
        self._subscribers[link.index] = (link, quality)
        log.info("camera: link %s subscribed to JPEG frames at quality %d", link.index, quality)

    def _on_command(self, msg: MAVLinkMessage, link: "Link", now_s: float) -> None:
        cmd = int(msg.command)
        p1, p2 = float(msg.param1), float(msg.param2)
        result = mavlink.MAV_RESULT_ACCEPTED
        reply: MAVLinkMessage | None = None
        if cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
            reply = self._requested(int(p1) if math.isfinite(p1) else -1, now_s)
            result = mavlink.MAV_RESULT_ACCEPTED if reply is not None else mavlink.MAV_RESULT_FAILED
        elif cmd == mavlink.MAV_CMD_REQUEST_CAMERA_INFORMATION:
            reply = self.camera_information(now_s)
        elif cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(p1, p2, float(msg.param3))
        elif cmd in (mavlink.MAV_CMD_CAMERA_TRACK_RECTANGLE, mavlink.MAV_CMD_CAMERA_TRACK_POINT):
            # The simulated tracker always locks onto the intruder; accept so a GCS can start it.
            if self._tracker_interval_s is None:
                self._tracker_interval_s = 1.0 / self.config.camera.fps
        elif cmd == mavlink.MAV_CMD_CAMERA_STOP_TRACKING:
            self._tracker_interval_s = None
        else:
            result = mavlink.MAV_RESULT_UNSUPPORTED
        self.ack(link, msg, cmd, result)
        if reply is not None:
            self.send(reply, link)

    def _requested(self, msg_id: int, now_s: float) -> MAVLinkMessage | None:
        if msg_id == mavlink.MAVLINK_MSG_ID_CAMERA_INFORMATION:
            return self.camera_information(now_s)
        if msg_id == mavlink.MAVLINK_MSG_ID_VIDEO_STREAM_INFORMATION:
            return self.video_stream_information()
        if msg_id == mavlink.MAVLINK_MSG_ID_CAMERA_TRACKING_IMAGE_STATUS:
            return self._tracking_status(self._report(now_s, advance_rng=False))
        return None

    def _set_interval(self, msg_id: float, interval_us: float, p3: float) -> int:
        if p3 != 0 or not math.isfinite(msg_id) or int(msg_id) != mavlink.MAVLINK_MSG_ID_CAMERA_TRACKING_IMAGE_STATUS:
            return mavlink.MAV_RESULT_DENIED
        if not math.isfinite(interval_us):
            return mavlink.MAV_RESULT_DENIED
        if interval_us < 0:
            self._tracker_interval_s = None
        elif interval_us == 0:
            self._tracker_interval_s = 1.0 / self.config.camera.fps
        else:
            self._tracker_interval_s = min(max(interval_us, 1000.0), 60e6) / 1e6
        return mavlink.MAV_RESULT_ACCEPTED

    def on_link_closed(self, link: "Link") -> None:
        self._subscribers.pop(link.index, None)

    # --- episodes ---------------------------------------------------------------------------
    def on_time_reset(self, now_s: float) -> None:
        self._boot_s = now_s if now_s < self._boot_s else self._boot_s
        self._next_frame_s = now_s
        self._next_tracker_s = now_s

    def reseed(self, seed: int) -> None:
        """A new episode: the tracker's noise sequence (and the scene, if configured) follow ``seed``."""
        self._rng = np.random.default_rng(seed)
        if self.config.vary_scene_on_reset and seed != self._scene_seed:
            self._scene_seed = seed
            self._crowns = None
            if self._renderer is not None:
                self._renderer.set_scene(seed)

    # --- periodic ---------------------------------------------------------------------------
    def update(self, now_s: float) -> None:
        if self.config.mode == "off":
            return
        if self._subscribers and now_s + 1e-9 >= self._next_frame_s:
            self._next_frame_s = _next_due(self._next_frame_s, 1.0 / self.config.camera.fps, now_s)
            self._send_frame(now_s)
        if self._tracker_interval_s is not None and now_s + 1e-9 >= self._next_tracker_s:
            self._next_tracker_s = _next_due(self._next_tracker_s, self._tracker_interval_s, now_s)
            self.send(self._tracking_status(self._report(now_s)))

    def truth(self) -> TruthBox:
        chaser, intruder = self._poses()
        return self._projector.truth(self.config.camera, chaser, intruder)

    def _scene_trees(self, scene_seed: int) -> Trees:
        """The trees of scene ``scene_seed`` (built without GL, ~0.1 s; the last one kept)."""
        if self._trees is None or self._trees[0] != scene_seed:
            self._trees = (scene_seed, build_scene(SceneConfig(seed=scene_seed)).trees)
        return self._trees[1]

    def tree_obstacles(self, seed: int) -> TreeObstacles:
        """The trees of the scene episode ``seed`` will draw, as obstacles for the mission's path."""
        scene_seed = seed if self.config.vary_scene_on_reset else self.config.scene_seed
        if self._obstacles is None or self._obstacles[0] != scene_seed:
            self._obstacles = (scene_seed, TreeObstacles.from_trees(self._scene_trees(scene_seed)))
        return self._obstacles[1]

    def hidden_share(self, chaser: Pose, intruder: Pose) -> float:
        """The share of the intruder's outline the scene's tree crowns hide from the camera."""
        if self._crowns is None:
            self._crowns = CrownOcclusion(self._scene_trees(self._scene_seed))
        return self._crowns.hidden_share(chaser.position_ned,
                                         body_to_world(self._outline_body, intruder.position_ned, intruder.euler))

    def _report(self, now_s: float, *, advance_rng: bool = True) -> tuple[float, float, float, float] | None:
        chaser, intruder = self._poses()
        truth = self._projector.truth(self.config.camera, chaser, intruder)
        hidden = self.hidden_share(chaser, intruder) if self.config.tracker_occlusion and truth.in_view else 0.0
        rng = self._rng if advance_rng else np.random.default_rng(int(now_s * 1000))
        c = self.config.camera
        return track(self.config.tracker, truth, c.width, c.height, rng, hidden).box

    def _tracking_status(self, box: tuple[float, float, float, float] | None) -> MAVLinkMessage:
        nan = float("nan")
        if box is None:
            return mavlink.MAVLink_camera_tracking_image_status_message(
                mavlink.CAMERA_TRACKING_STATUS_FLAGS_IDLE, mavlink.CAMERA_TRACKING_MODE_NONE, 0,
                nan, nan, nan, nan, nan, nan, nan, 0)
        x0, y0, x1, y1 = box
        return mavlink.MAVLink_camera_tracking_image_status_message(
            mavlink.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE, mavlink.CAMERA_TRACKING_MODE_RECTANGLE,
            mavlink.CAMERA_TRACKING_TARGET_DATA_IN_STATUS, (x0 + x1) / 2, (y0 + y1) / 2, nan, x0, y0, x1, y1, 0)

    def _send_frame(self, now_s: float) -> None:
        import cv2  # only the frames mode needs OpenCV and GL

        if self._renderer is None:
            from flightsim.render.renderer import ChaseRenderer

            self._renderer = ChaseRenderer(SceneConfig(seed=self._scene_seed), self.config.camera)
        chaser, intruder = self._poses()
        frame = self._renderer.render(chaser, intruder, now_s)
        self.last_frame = frame
        bgr = cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR)
        c = self.config.camera
        encoded: dict[int, bytes] = {}
        captured = mavlink.MAVLink_camera_image_captured_message(
            self._time_boot_ms(now_s), 0, 1, 0, 0, 0, int(-chaser.position_ned[2] * 1000),
            euler_to_quaternion(chaser.euler), self.image_index, 1, b"")
        for link, quality in list(self._subscribers.values()):
            data = encoded.get(quality)
            if data is None:
                ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, quality])
                data = buf.tobytes() if ok else b""
                encoded[quality] = data
            if not data or len(data) > MAX_FRAME_BYTES:
                log.warning("camera: frame %d not sent (%d bytes)", self.image_index, len(data))
                continue
            packets = -(-len(data) // PAYLOAD)
            self.send(captured, link)
            self.send(mavlink.MAVLink_data_transmission_handshake_message(
                IMG_JPEG, len(data), c.width, c.height, packets, PAYLOAD, quality), link)
            for seq in range(packets):
                chunk = data[seq * PAYLOAD:(seq + 1) * PAYLOAD]
                self.send(mavlink.MAVLink_encapsulated_data_message(seq, chunk.ljust(PAYLOAD, b"\0")), link)
        self.image_index += 1
        self.frames_sent += 1


def _next_due(due: float, interval: float, now_s: float) -> float:
    nxt = due + interval
    return nxt if nxt > now_s else now_s + interval


def _padded(text: str, n: int) -> list[int]:
    raw = text.encode("ascii", "replace")[:n]
    return list(raw.ljust(n, b"\0"))


# --- the `chase sitl` plugin ---------------------------------------------------------------------
_DEFAULT_TRACKER = TrackerModel()


def add_arguments(p) -> None:  # noqa: ANN001 - argparse parser
    """Camera options of ``chase sitl`` (``--camera`` itself is the SITL's)."""
    g = p.add_argument_group("camera (compid 100)")
    g.add_argument("--camera-width", type=int, default=320, help="image width, px (default 320)")
    g.add_argument("--camera-height", type=int, default=240, help="image height, px (default 240)")
    g.add_argument("--camera-hfov", type=float, default=90.0, help="horizontal field of view, deg (default 90)")
    g.add_argument("--camera-fps", type=float, default=15.0, help="frames per simulated second (default 15)")
    g.add_argument("--camera-quality", type=int, default=80, help="default JPEG quality 1-100 (default 80)")
    g.add_argument("--camera-pitch", type=float, default=0.0, help="mount pitch, deg, positive up (default 0)")
    g.add_argument("--scene-seed", type=int, default=0, help="seed of the rendered world (default 0)")
    g.add_argument("--vary-scene", action="store_true", help="rebuild the scene from every episode's reset seed")
    g.add_argument("--tracker-miss", type=float, default=_DEFAULT_TRACKER.miss_probability,
                   help="on-board tracker: miss probability per frame (default %(default)s)")
    g.add_argument("--tracker-false-alarm", type=float, default=_DEFAULT_TRACKER.false_alarm_probability,
                   help="on-board tracker: false-alarm probability per frame (default %(default)s)")
    g.add_argument("--tracker-occlusion", action="store_true",
                   help="on-board tracker: miss an intruder more than half hidden by the scene's tree crowns "
                        "(default: it sees through them)")


def config_from_args(mode: str, args) -> CameraComponentConfig:  # noqa: ANN001 - argparse namespace
    get = (lambda name, default: getattr(args, name, default)) if args is not None else (lambda _n, d: d)
    camera = CameraConfig(width=get("camera_width", 320), height=get("camera_height", 240),
                          hfov_deg=get("camera_hfov", 90.0), fps=get("camera_fps", 15.0),
                          jpeg_quality=get("camera_quality", 80), mount_pitch_deg=get("camera_pitch", 0.0))
    tracker = TrackerModel(miss_probability=get("tracker_miss", _DEFAULT_TRACKER.miss_probability),
                           false_alarm_probability=get("tracker_false_alarm", _DEFAULT_TRACKER.false_alarm_probability))
    return CameraComponentConfig(mode=mode, camera=camera, scene_seed=get("scene_seed", 0),
                                 vary_scene_on_reset=get("vary_scene", False), tracker=tracker,
                                 tracker_occlusion=get("tracker_occlusion", False))


class _CameraResetHook:
    """Step hook: reseeds the camera's tracker (and scene, if asked) with each episode's seed."""

    def __init__(self, camera: CameraComponent) -> None:
        self.camera = camera

    def before_step(self, sitl, t: float) -> None:  # noqa: ANN001
        return None

    def on_reset(self, sitl, seed: int) -> None:  # noqa: ANN001
        self.camera.reseed(seed)


def _import_renderer() -> None:
    started = time.perf_counter()
    try:
        import flightsim.render.renderer  # noqa: F401 - the module cache keeps it for the first frame
    except Exception:  # the first frame's own import reports it where it matters
        log.exception("camera: renderer import failed")
        return
    log.info("camera: renderer imported in %.1f s", time.perf_counter() - started)


def install(sitl, mode: str, args=None) -> CameraComponent:  # noqa: ANN001 - autopilot_bridge.sitl.Sitl
    """Add the camera to a running SITL: poses are read from the world at every frame."""
    config = config_from_args(mode, args)

    def poses() -> tuple[Pose, Pose]:
        v = sitl.world.vehicles  # the world is rebuilt on reset: look it up every time
        return Pose.of(v["chaser"].state), Pose.of(v["intruder"].state)

    camera = CameraComponent(config, poses, sysid=sitl.sysids["chaser"])
    sitl.endpoint.add(camera)
    sitl.add_step_hook(_CameraResetHook(camera))
    sitl.camera = camera
    sitl.obstacles_for = camera.tree_obstacles
    if mode == "frames":
        # importing pyrender/OpenGL takes seconds (17 s measured under load): start it now, beside the
        # boot, instead of inside the first lockstep span that renders (a client's reset would time out)
        threading.Thread(target=_import_renderer, name="renderer-import", daemon=True).start()
    log.info("camera: %s mode, %dx%d at %.0f fps", mode, config.camera.width, config.camera.height, config.camera.fps)
    return camera
