"""The same link through MAVProxy as a router (peer on TCP like SITL's SERIAL0, link on UDP), as in the field."""

from __future__ import annotations

import socket
import subprocess

import pytest
from programs import script
from rover_peer import drive_for, free_port, rover_and_link, wait_until

from vehicle_link import watchdog as wd

pytestmark = pytest.mark.slow


def start_mavproxy(tcp_port: int, udp_port: int, tmp_path) -> subprocess.Popen:
    """MAVProxy as users run it: --master to the vehicle, --out to the ground station."""
    return subprocess.Popen(
        [
            script("mavproxy.py"),
            f"--master=tcp:127.0.0.1:{tcp_port}",
            f"--out=udp:127.0.0.1:{udp_port}",
            "--daemon",
            "--non-interactive",
            "--default-modules=",
            "--state-basedir",
            str(tmp_path),
            "--source-system=254",
        ],
        stdout=open(tmp_path / "mavproxy.out", "w"),
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        cwd=tmp_path,
    )


@pytest.mark.timeout(90)
def test_drive_through_mavproxy(tmp_path):
    tcp_port, udp_port = free_port(socket.SOCK_STREAM), free_port()
    with rover_and_link(
        peer_url=f"tcpin:127.0.0.1:{tcp_port}",
        link_url=f"udpin:127.0.0.1:{udp_port}",
        arm=True,
        tlog=str(tmp_path / "v.tlog"),
        link={"connect_timeout_s": 30.0},
    ) as (peer, vehicle):
        proxy = start_mavproxy(tcp_port, udp_port, tmp_path)
        try:
            vehicle.start()
            assert vehicle.status().armed and peer.armed
            drive_for(vehicle, 2.5, 0.0, 0.6)
            assert peer.truth().position[0] > 1.0
            assert abs(vehicle.observe().x - peer.truth().position[0]) < 0.6
            peer.muted = True
            took = wait_until(
                lambda: vehicle.status().watchdog == wd.LINK_LOST and peer.rc_input(3) == 1500, 3.0
            )
            assert took is not None and took < 1.0 + 0.25 + 0.75
            peer.muted = False
            vehicle.stop()
            assert wait_until(lambda: not peer.armed and peer.rc_input(3) is None, 3.0) is not None
        finally:
            proxy.terminate()
            try:
                proxy.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proxy.kill()
                proxy.wait()
