"""Start and stop ``chase sitl`` as a child process for training and evaluation.

The agent does not import the simulator (it only has MAVLink): it runs ``python -m chase sitl``
like any other program, in lockstep, on instance ``-I N`` so ports do not clash (TCP 5760 + 10N,
UDP sent to 14550 + 10N), and talks to it over UDP. The child's output goes to a log file whose
tail is quoted if it dies.
"""

from __future__ import annotations

import errno
import logging
import os
import signal
import socket
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

log = logging.getLogger(__name__)

REPO_ROOT = Path(__file__).resolve().parents[1]
# The paper's episodes (random starts in +-5 m, intruder 1-5 m/s, sprints when approached), as a
# mission file the SITL's player reads; a path only, the agent does not import ``missions``.
PAPER_MISSION = REPO_ROOT / "missions" / "paper.yaml"


def udp_port(instance: int) -> int:
    """Where the SITL of instance N sends its UDP MAVLink (as sim_vehicle.py's MAVProxy ``--out``)."""
    return 14550 + 10 * instance


def udp_url(instance: int) -> str:
    """Where the agent listens for instance N (SITL sends to 127.0.0.1:14550 + 10N)."""
    return f"udpin:127.0.0.1:{udp_port(instance)}"


class InstanceInUse(RuntimeError):
    """The SITL instance asked for has ports another run holds."""


class SitlExited(RuntimeError):
    """The SITL child process ended on its own; the message carries its exit code and last output."""


def tcp_port(instance: int) -> int:
    """The SITL's MAVLink TCP server for instance N (SERIAL0, as ArduPilot SITL)."""
    return 5760 + 10 * instance


def ports_in_use(instance: int, *, tcp: bool = True, udp: bool = True) -> list[str]:
    """Which of instance N's ports something on this machine already holds: the SITL's TCP server
    and the UDP port its agent listens on. Another SITL or evaluation worker on the same instance
    would take the traffic of both runs (a UDP port bound twice with SO_REUSEADDR delivers to one)."""
    held = []
    checks = ([(socket.SOCK_STREAM, tcp_port(instance), "TCP")] if tcp else []) + (
        [(socket.SOCK_DGRAM, udp_port(instance), "UDP")] if udp else [])
    for kind, port, name in checks:
        with socket.socket(socket.AF_INET, kind) as s:
            if kind == socket.SOCK_STREAM:  # a closed run's TIME_WAIT is not a holder; a listener is
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind(("127.0.0.1", port))
            except OSError as exc:
                if exc.errno != errno.EADDRINUSE:
                    raise
                held.append(f"{name} {port}")
    return held


@dataclass
class SitlOptions:
    instance: int = 0
    lockstep: bool = True
    camera: str = "tracker"  # off | frames | tracker
    camera_size: tuple[int, int] | None = None  # frames: --camera-width/--camera-height (None: the SITL's 320x240)
    camera_fps: float | None = None  # frames: --camera-fps (None: the SITL's 15)
    camera_pitch_deg: float = 0.0  # --camera-pitch: the camera tilted up from the nose (frames and tracker)
    mission: str | None = None
    extra: list[str] = field(default_factory=list)
    log_path: Path | None = None
    state_dir: Path | None = None  # saved parameters (and the tlog, if kept)
    tlog: bool = False  # a training run's tlog grows by ~1 MB per simulated minute: off unless asked


class SitlProcess:
    """``with SitlProcess(opts) as sitl: ...`` runs the simulator for the block's duration."""

    def __init__(self, options: SitlOptions) -> None:
        self.options = options
        self.proc: subprocess.Popen | None = None
        self._log_file = None

    @property
    def url(self) -> str:
        return udp_url(self.options.instance)

    def command(self) -> list[str]:
        o = self.options
        cmd = [sys.executable, "-m", "chase", "sitl", "-I", str(o.instance), "--camera", o.camera]
        if o.camera_size is not None:
            cmd += ["--camera-width", str(o.camera_size[0]), "--camera-height", str(o.camera_size[1])]
        if o.camera_fps is not None:
            cmd += ["--camera-fps", f"{o.camera_fps:g}"]
        if o.camera_pitch_deg:
            cmd += ["--camera-pitch", f"{o.camera_pitch_deg:g}"]
        if o.lockstep:
            cmd.append("--lockstep")
        if o.mission:
            cmd += ["--mission", str(o.mission)]
        if o.state_dir is not None:
            cmd += ["--state-dir", str(o.state_dir)]
        if not o.tlog:
            cmd.append("--no-tlog")
        return cmd + list(o.extra)

    def check_ports(self, *, udp: bool = True) -> None:
        """Refuse an instance whose ports are taken (call before binding the agent's UDP port; ``start``
        checks the TCP one itself): two runs on one instance would steer each other's simulator."""
        o = self.options
        held = ports_in_use(o.instance, tcp="--no-tcp" not in o.extra, udp=udp)
        if held:
            raise InstanceInUse(f"SITL instance -I {o.instance}: {' and '.join(held)} already in use (another SITL, "
                               "training or evaluation on this instance? `--workers W` takes -I N to N+W-1); "
                               "choose another -I")

    def start(self) -> "SitlProcess":
        self.check_ports(udp=False)
        cmd = self.command()
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO_ROOT), env.get("PYTHONPATH", "")) if p)
        if self.options.log_path is not None:
            self.options.log_path.parent.mkdir(parents=True, exist_ok=True)
            self._log_file = open(self.options.log_path, "ab")
        out = self._log_file or subprocess.DEVNULL
        log.info("starting SITL: %s", " ".join(cmd))
        # Own process group: a Ctrl-C to the trainer must not kill the SITL before we stop it cleanly.
        self.proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        return self

    def check_alive(self) -> None:
        if self.proc is not None and self.proc.poll() is not None:
            raise SitlExited(f"SITL exited with code {self.proc.returncode}{self._tail()}")

    def _tail(self, n: int = 2000) -> str:
        path = self.options.log_path
        if path is None or not path.exists():
            return ""
        text = path.read_bytes()[-n:].decode("utf-8", "replace")
        return f"; last output ({path}):\n{text}"

    def stop(self, timeout_s: float = 5.0) -> None:
        if self.proc is None:
            return
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                log.warning("SITL did not stop on SIGTERM; killing pid %d", self.proc.pid)
                self.proc.kill()
                self.proc.wait(timeout_s)
        self.proc = None
        if self._log_file:
            self._log_file.close()
            self._log_file = None

    def __enter__(self) -> "SitlProcess":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
