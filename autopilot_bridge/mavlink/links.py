"""MAVLink links: the TCP server (SITL's SERIAL0), UDP outputs (MAVProxy-style ``--out``), polled.

Every socket is non-blocking and read from the simulation loop through one ``selectors`` selector,
so the endpoint never blocks on a peer. Each link has its own pymavlink parser (stream state) and
its own sequence counter per source (sysid, compid), as ArduPilot keeps one per channel, so a
client's packet-loss count stays at zero. No input can raise out of :meth:`LinkSet.poll`: parser
faults are counted and the parser is replaced.
"""

from __future__ import annotations

import errno
import logging
import selectors
import socket
import time
from dataclasses import dataclass, field
from typing import Callable

from autopilot_bridge.mavlink.dialect import MAVLink, MAVLinkMessage, mavlink

log = logging.getLogger(__name__)

# Per-poll read budget so that a flood cannot starve the physics loop (the kernel drops the rest):
# at most this many datagrams / bytes per link, and no more reading once POLL_BUDGET_S is spent.
MAX_DATAGRAMS_PER_POLL = 128
MAX_TCP_BYTES_PER_POLL = 65536
POLL_BUDGET_S = 0.003
# A TCP peer that does not read is dropped from, not waited for (ArduPilot checks txspace()).
TCP_TX_LIMIT = 256 * 1024
UDP_TX_BUDGET = 64 * 1024  # what txspace() reports on UDP, where the kernel does the queueing


@dataclass(slots=True)
class LinkStats:
    rx_bytes: int = 0
    rx_packets: int = 0
    rx_errors: int = 0  # bad prefix/CRC/length, parser faults
    rx_unknown: int = 0  # well-formed packets of message ids the dialect does not know
    tx_bytes: int = 0
    tx_packets: int = 0
    tx_dropped: int = 0


class Link:
    """One MAVLink channel to one peer (a TCP connection or a UDP destination)."""

    kind = "link"

    def __init__(self, name: str, index: int) -> None:
        self.name = name
        self.index = index
        self.stats = LinkStats()
        self.closed = False
        self._parser = self._new_parser()
        self._encoders: dict[tuple[int, int], MAVLink] = {}

    @staticmethod
    def _new_parser() -> MAVLink:
        parser = MAVLink(None)
        parser.robust_parsing = True  # bad bytes come back as MAVLink_bad_data, not exceptions
        return parser

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.index} {self.name}>"

    # --- receive ------------------------------------------------------------------------------
    def resync(self) -> None:
        """Forget any partial packet (a datagram boundary is a packet boundary on UDP)."""
        p = self._parser
        p.buf = bytearray()
        p.buf_index = 0
        p.expected_length = mavlink.HEADER_LEN_V1 + 2
        p.have_prefix_error = False

    def parse(self, data: bytes) -> list[MAVLinkMessage]:
        """Feed raw bytes; return the valid messages among them (errors are only counted)."""
        self.stats.rx_bytes += len(data)
        out: list[MAVLinkMessage] = []
        try:
            msgs = self._parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - pymavlink may raise anything on hostile input
            log.debug("%s: parser fault, parser reset", self.name, exc_info=True)
            self.stats.rx_errors += 1
            self._parser = self._new_parser()
            return out
        for m in msgs:
            if isinstance(m, mavlink.MAVLink_bad_data):
                self.stats.rx_errors += 1
            elif m.get_msgId() < 0 or m.get_type().startswith("UNKNOWN"):
                self.stats.rx_unknown += 1
            else:
                self.stats.rx_packets += 1
                out.append(m)
        return out

    # --- send ---------------------------------------------------------------------------------
    def pack(self, msg: MAVLinkMessage, sysid: int, compid: int) -> bytes:
        enc = self._encoders.get((sysid, compid))
        if enc is None:
            enc = self._encoders[(sysid, compid)] = MAVLink(None, srcSystem=sysid, srcComponent=compid)
        buf = msg.pack(enc)
        enc.seq = (enc.seq + 1) % 256
        return buf

    def send(self, msg: MAVLinkMessage, sysid: int, compid: int) -> bytes | None:
        """Pack with this link's sequence for (sysid, compid) and write; None if it was dropped."""
        if self.closed:
            return None
        buf = self.pack(msg, sysid, compid)
        if self.write(buf):
            self.stats.tx_packets += 1
            self.stats.tx_bytes += len(buf)
            return buf
        self.stats.tx_dropped += 1
        return None

    def write(self, data: bytes) -> bool:  # pragma: no cover - abstract
        raise NotImplementedError

    def txspace(self) -> int:
        return UDP_TX_BUDGET

    def flush(self) -> None:
        """Push queued bytes (TCP)."""

    def close(self) -> None:
        self.closed = True
        sock = getattr(self, "sock", None)  # every concrete link owns one socket
        if sock is not None:
            try:
                sock.close()
            except OSError:
                pass


class UdpLink(Link):
    """A UDP output: datagrams go to ``dest`` from our own socket; replies from anywhere are read.

    This is MAVProxy's ``--out`` / ArduPilot's ``udpclient``: the GCS listens (``udpin:``) and
    answers to our source port.
    """

    kind = "udp"

    def __init__(self, name: str, index: int, sock: socket.socket, dest: tuple[str, int]) -> None:
        super().__init__(name, index)
        self.sock = sock
        self.dest = dest

    def write(self, data: bytes) -> bool:
        try:
            self.sock.sendto(data, self.dest)
            return True
        except OSError as exc:  # ECONNREFUSED after an ICMP unreachable, ENOBUFS, EAGAIN: drop
            if exc.errno not in (errno.ECONNREFUSED, errno.EAGAIN, errno.ENOBUFS, errno.EWOULDBLOCK):
                log.debug("%s: sendto failed: %s", self.name, exc)
            return False

    def read_ready(self, deadline: float = float("inf")) -> list[MAVLinkMessage]:
        out: list[MAVLinkMessage] = []
        for _ in range(MAX_DATAGRAMS_PER_POLL):
            if time.perf_counter() > deadline:
                break
            try:
                data, _addr = self.sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # ECONNREFUSED from an earlier send and the like: nothing to read
                break
            # pymavlink drops a whole claimed length on a bad CRC; a garbage header must not
            # swallow the valid packets of the next datagrams, so each datagram parses alone.
            self.resync()
            out.extend(self.parse(data))
        return out

class TcpLink(Link):
    """One accepted TCP client; a queue that never grows past TCP_TX_LIMIT."""

    kind = "tcp"

    def __init__(self, name: str, index: int, sock: socket.socket) -> None:
        super().__init__(name, index)
        self.sock = sock
        self._out = bytearray()

    def write(self, data: bytes) -> bool:
        if len(self._out) + len(data) > TCP_TX_LIMIT:
            return False
        self._out += data
        self.flush()
        return not self.closed

    def txspace(self) -> int:
        return max(0, TCP_TX_LIMIT - len(self._out))

    def flush(self) -> None:
        while self._out and not self.closed:
            try:
                n = self.sock.send(self._out)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.close()
                return
            del self._out[:n]

    def read_ready(self, deadline: float = float("inf")) -> list[MAVLinkMessage]:
        out: list[MAVLinkMessage] = []
        budget = MAX_TCP_BYTES_PER_POLL
        while budget > 0 and time.perf_counter() <= deadline:
            try:
                data = self.sock.recv(min(budget, 16384))
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self.close()
                break
            if not data:  # peer closed
                self.close()
                break
            budget -= len(data)
            out.extend(self.parse(data))
        return out

@dataclass(slots=True)
class LinkConfig:
    """Where the endpoint listens and sends (ArduPilot SITL's map shifted by 10 per instance)."""

    instance: int = 0
    tcp_port: int | None = None  # None: 5760 + 10*instance; 0: no TCP server
    udp_out: list[tuple[str, int]] = field(default_factory=list)  # default output added by from_instance
    bind_all: bool = False

    @classmethod
    def from_instance(cls, instance: int, *, extra_out: list[tuple[str, int]] = (), bind_all: bool = False,
                      udp_default: bool = True) -> "LinkConfig":
        outs = [("127.0.0.1", 14550 + 10 * instance)] if udp_default else []
        outs += list(extra_out)
        return cls(instance, 5760 + 10 * instance, outs, bind_all)

    @property
    def bind_host(self) -> str:
        return "0.0.0.0" if self.bind_all else "127.0.0.1"


def parse_hostport(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (or ``udp:HOST:PORT`` / ``udpout:HOST:PORT`` as MAVProxy writes it)."""
    parts = text.split(":")
    if parts and parts[0] in ("udp", "udpout"):
        parts = parts[1:]
    if len(parts) != 2 or not parts[1].isdigit() or not 0 < int(parts[1]) < 65536:
        raise ValueError(f"expected HOST:PORT, got {text!r}")
    return parts[0] or "127.0.0.1", int(parts[1])


class LinkSet:
    """All links of one endpoint and the selector that polls them."""

    def __init__(self, config: LinkConfig) -> None:
        self.config = config
        self.sel = selectors.DefaultSelector()
        self.links: list[Link] = []
        self._next_index = 0
        self._listener: socket.socket | None = None
        self.on_link_added: Callable[[Link], None] | None = None
        self.on_link_closed: Callable[[Link], None] | None = None
        self.tcp_address: tuple[str, int] | None = None
        self._open()

    # --- set-up -------------------------------------------------------------------------------
    def _open(self) -> None:
        cfg = self.config
        if cfg.tcp_port:
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind((cfg.bind_host, cfg.tcp_port))
            s.listen(8)
            s.setblocking(False)
            self._listener = s
            self.tcp_address = s.getsockname()
            self.sel.register(s, selectors.EVENT_READ, None)
            log.info("MAVLink TCP server on %s:%d", *self.tcp_address)
        for host, port in cfg.udp_out:
            self.add_udp_out(host, port)

    def add_udp_out(self, host: str, port: int) -> UdpLink:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        loopback = host == "localhost" or host.startswith("127.")
        # A loopback-bound socket cannot reach another host, so an explicit remote --out binds wide.
        s.bind((self.config.bind_host if loopback else "0.0.0.0", 0))
        s.setblocking(False)
        link = UdpLink(f"udp:{host}:{port}", self._take_index(), s, (host, port))
        self._register(link)
        log.info("MAVLink UDP output to %s:%d (from local port %d)", host, port, s.getsockname()[1])
        return link

    def _take_index(self) -> int:
        i = self._next_index
        self._next_index += 1
        return i

    def _register(self, link: Link) -> None:
        self.links.append(link)
        self.sel.register(link.sock, selectors.EVENT_READ, link)  # type: ignore[attr-defined]
        if self.on_link_added is not None:
            self.on_link_added(link)

    def _accept(self) -> None:
        assert self._listener is not None
        for _ in range(8):
            try:
                conn, addr = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                log.warning("accept failed: %s", exc)
                return
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            link = TcpLink(f"tcp:{addr[0]}:{addr[1]}", self._take_index(), conn)
            log.info("MAVLink TCP client %s connected", link.name)
            self._register(link)

    def has_tcp_client(self) -> bool:
        return any(isinstance(l, TcpLink) and not l.closed for l in self.links)

    # --- run ----------------------------------------------------------------------------------
    def poll(self, timeout: float, on_message: Callable[[Link, MAVLinkMessage], None]) -> int:
        """Wait up to ``timeout`` s for input, hand every parsed message over; returns how many."""
        try:
            events = self.sel.select(timeout)
        except (InterruptedError, OSError):
            return 0
        count = 0
        deadline = time.perf_counter() + POLL_BUDGET_S
        for key, _ in events:
            link = key.data
            if link is None:
                self._accept()
                continue
            msgs = link.read_ready(deadline)
            for m in msgs:
                count += 1
                on_message(link, m)
            if link.closed:
                self._drop(link)
        return count

    def flush(self) -> None:
        for link in self.links:
            if isinstance(link, TcpLink):
                link.flush()
                if link.closed:
                    self._drop(link)

    def _drop(self, link: Link) -> None:
        if link not in self.links:
            return
        self.links.remove(link)
        try:
            self.sel.unregister(link.sock)  # type: ignore[attr-defined]
        except (KeyError, ValueError, OSError):
            pass
        log.info("MAVLink link %s closed", link.name)
        if self.on_link_closed is not None:
            self.on_link_closed(link)

    def close(self) -> None:
        for link in list(self.links):
            link.flush()
            link.close()
            self._drop(link)
        if self._listener is not None:
            try:
                self.sel.unregister(self._listener)
            except (KeyError, ValueError):
                pass
            self._listener.close()
            self._listener = None
        self.sel.close()
