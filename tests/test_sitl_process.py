"""Starting `chase sitl` for a run: an instance whose ports another run holds is refused, with why."""

from __future__ import annotations

import socket
import subprocess
import sys

import pytest

from agent.sitl_process import ports_in_use, tcp_port, udp_port
from tests.sitl_helpers import free_instance, sitl


def test_a_held_udp_port_is_found_and_refused(tmp_path) -> None:
    n = free_instance()
    assert ports_in_use(n) == []
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as held:
        held.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as pymavlink's udpin binds
        held.bind(("127.0.0.1", udp_port(n)))
        assert ports_in_use(n) == [f"UDP {udp_port(n)}"]
        with pytest.raises(RuntimeError, match=rf"-I {n}: UDP {udp_port(n)} already in use"):
            sitl(tmp_path, instance=n).check_ports()
    assert ports_in_use(n) == []


def test_start_refuses_an_instance_whose_tcp_server_port_is_taken(tmp_path) -> None:
    n = free_instance()
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as held:
        held.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        held.bind(("127.0.0.1", tcp_port(n)))
        held.listen(1)
        proc = sitl(tmp_path, instance=n)
        with pytest.raises(RuntimeError, match=rf"TCP {tcp_port(n)} already in use"):
            proc.start()
        assert proc.proc is None  # nothing was started
        assert sitl(tmp_path, instance=n, extra=["--no-tcp"]).check_ports(udp=False) is None


def test_chase_eval_on_a_taken_instance_says_so(tmp_path) -> None:
    n = free_instance()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as held:
        held.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        held.bind(("127.0.0.1", udp_port(n)))
        done = subprocess.run([sys.executable, "-m", "chase", "eval", "--policy", "pid", "--episodes", "1",
                               "-I", str(n), "--out", str(tmp_path / "run"), "--no-progress"],
                              capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert f"chase eval: SITL instance -I {n}: UDP {udp_port(n)} already in use" in done.stderr
    assert "Traceback" not in done.stderr
