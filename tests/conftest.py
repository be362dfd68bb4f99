"""Shared test set-up: off-screen EGL rendering and loopback-only ports."""

import os

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


# --- SITL harness (autopilot_bridge.sitl in a thread, a real pymavlink client over real UDP) ---------
import random  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402

import pytest  # noqa: E402

from agent.sitl_process import ports_in_use  # noqa: E402

_USED_INSTANCES: set[int] = set()


def free_sitl_instance(lo: int = 20, hi: int = 60) -> int:
    """A random SITL instance number in [lo, hi] whose ports are free and not used by this session."""
    candidates = [i for i in range(lo, hi + 1) if i not in _USED_INSTANCES]
    random.shuffle(candidates)
    for i in candidates:
        if not ports_in_use(i):
            _USED_INSTANCES.add(i)
            return i
    raise RuntimeError(f"no free SITL instance in {lo}..{hi}")


class SitlHarness:
    """A lockstep (or free-running) SITL in a thread and a pymavlink GCS (sysid 255) listening on
    udpin:127.0.0.1:14550+10N, as sim_vehicle.py users do. Time only moves on :meth:`advance`."""

    def __init__(self, tmp_path, *, lockstep: bool = True, instance: int | None = None, **config) -> None:
        os.environ["MAVLINK20"] = "1"
        from pymavlink import mavutil

        from autopilot_bridge.sitl import Sitl, SitlConfig

        if "v20" not in mavutil.mavlink.__name__:
            mavutil.set_dialect("ardupilotmega")
        self.mavutil = mavutil
        self.instance = free_sitl_instance() if instance is None else instance
        config.setdefault("state_dir", tmp_path / "sitl-state")
        self.config = SitlConfig(instance=self.instance, lockstep=lockstep, **config)
        # The client socket exists before the SITL sends its first heartbeat.
        self.mav = mavutil.mavlink_connection(f"udpin:127.0.0.1:{14550 + 10 * self.instance}",
                                              source_system=255, source_component=190, dialect="ardupilotmega")
        # An 8 s span at 20 Hz streams is ~400 datagrams ending in its ack, each charged ~1-2 kB of
        # buffer by the kernel: a default 208 kB buffer drops the end when this thread falls behind.
        from agent.mavconn import raise_rcvbuf

        raise_rcvbuf(self.mav.port, f"the harness's udpin on instance {self.instance}")
        self.sitl = Sitl(self.config)
        self.stop_event = threading.Event()
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, name=f"sitl-I{self.instance}", daemon=True)
        self.thread.start()
        self.log: list = []  # every message received, in order
        self._stash: list = []  # received while a command() waited for its ack
        # udpin learns where to reply from the first datagram: the boot heartbeat at t = 0.
        hb = self.mav.wait_heartbeat(timeout=10)
        assert hb is not None, "no heartbeat from the SITL"
        self.first_heartbeat = hb

    def _run(self) -> None:
        try:
            self.sitl.run(self.stop_event)
        except BaseException as exc:  # noqa: BLE001 - reported by check()
            self.error = exc
            raise

    def check(self) -> None:
        assert self.error is None, f"SITL thread died: {self.error!r}"
        assert self.thread.is_alive(), "SITL thread stopped"

    # --- receiving ------------------------------------------------------------------------------
    def recv(self, timeout: float = 0.2):
        m = self.mav.recv_match(blocking=True, timeout=timeout)
        if m is not None and m.get_type() != "BAD_DATA":
            self.log.append(m)
            return m
        return None

    def drain(self, seconds: float = 0.05) -> list:
        out, end = [], time.monotonic() + seconds
        while time.monotonic() < end:
            m = self.recv(max(0.0, end - time.monotonic()))
            if m is not None:
                out.append(m)
        return out

    def wait(self, predicate, timeout: float = 5.0, what: str = "message", *, keep: bool = False):
        """The first message matching ``predicate`` (also among those a command() wait passed over);
        with ``keep`` the others are kept for a later wait."""
        for i, m in enumerate(self._stash):
            if predicate(m):
                del self._stash[i]
                return m
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.recv(0.1)
            if m is not None and predicate(m):
                return m
            if m is not None and keep:
                self._stash.append(m)
        self.check()
        raise AssertionError(f"timed out waiting for {what}")

    # --- sending --------------------------------------------------------------------------------
    def advance(self, ms: int, timeout: float = 30.0) -> list:
        """Simulate ``ms`` (lockstep); returns every message that arrived before the ack."""
        from autopilot_bridge import world_control as wc

        self._stash.clear()
        self.mav.mav.command_long_send(1, wc.WORLD_CONTROL_COMPID, wc.CMD_ADVANCE, 0, ms, 0, 0, 0, 0, 0, 0)
        out, end = [], time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.recv(0.2)
            if m is None:
                continue
            if (m.get_type() == "COMMAND_ACK" and m.command == wc.CMD_ADVANCE
                    and m.get_srcComponent() == wc.WORLD_CONTROL_COMPID):
                assert m.result == 0, f"CMD_ADVANCE refused: {m}"
                return out
            out.append(m)
        self.check()
        raise AssertionError(f"no ack for a {ms} ms advance")

    def command(self, command: int, *params: float, sysid: int = 1, compid: int = 1, timeout: float = 3.0):
        """COMMAND_LONG; returns its COMMAND_ACK (commands are answered while paused, too)."""
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.mav.command_long_send(sysid, compid, command, 0, *p)
        return self.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command
                         and m.get_srcSystem() == sysid, timeout, f"COMMAND_ACK {command}", keep=True)

    def advance_until(self, predicate, max_ms: int, step_ms: int = 100, what: str = "condition") -> float:
        """Advance in steps until ``predicate(messages_of_step)`` holds; returns sim seconds used."""
        used = 0
        while used < max_ms:
            msgs = self.advance(step_ms)
            used += step_ms
            if predicate(msgs):
                return used / 1000.0
        raise AssertionError(f"{what} not reached within {max_ms} ms of simulated time")

    def close(self) -> None:
        self.stop_event.set()
        self.thread.join(10)
        self.sitl.close()
        self.mav.close()


@pytest.fixture
def sitl(tmp_path):
    """A lockstep SITL on a random free instance with a pymavlink client; closed afterwards."""
    h = SitlHarness(tmp_path)
    try:
        yield h
    finally:
        h.close()


@pytest.fixture
def sitl_factory(tmp_path):
    """Build SitlHarness objects with custom options; all are closed afterwards."""
    made: list[SitlHarness] = []

    def make(**kwargs) -> SitlHarness:
        sub = tmp_path / f"h{len(made)}"
        sub.mkdir()
        h = SitlHarness(sub, **kwargs)
        made.append(h)
        return h

    try:
        yield make
    finally:
        for h in made:
            h.close()
