"""Bad input at the link: every case is a clear error within its timeout, never a hang."""

from __future__ import annotations

import os
import socket
import threading
import time

import pytest
from rover_peer import free_port, rover_and_link

from vehicle_link.errors import ArmingError, LinkError
from vehicle_link.mavlink import MavlinkVehicle


@pytest.mark.timeout(20)
def test_unreachable_tcp_is_a_clear_error():
    port = free_port(socket.SOCK_STREAM)
    vehicle = MavlinkVehicle(link={"url": f"tcp:127.0.0.1:{port}"})
    t0 = time.monotonic()
    with pytest.raises(LinkError, match=f"tcp:127.0.0.1:{port}.*refused"):
        vehicle.start()
    assert time.monotonic() - t0 < 5.0


@pytest.mark.timeout(20)
def test_silent_udp_times_out_naming_the_connection():
    url = f"udpin:127.0.0.1:{free_port()}"
    vehicle = MavlinkVehicle(link={"url": url, "connect_timeout_s": 1.0})
    t0 = time.monotonic()
    with pytest.raises(LinkError, match=f"no heartbeat .*{url}.*nothing received"):
        vehicle.start()
    assert time.monotonic() - t0 < 3.0


@pytest.mark.timeout(20)
@pytest.mark.parametrize(
    "url, message",
    [
        ("/dev/ttyNOSUCHDEVICE", "does not exist"),
        ("udpin:127.0.0.1", "expected SCHEME:HOST:PORT"),
        ("flight.tlog", "log file"),
    ],
)
def test_bad_connection_strings(url, message):
    with pytest.raises(LinkError, match=message):
        MavlinkVehicle(link={"url": url}).start()


@pytest.mark.timeout(20)
@pytest.mark.slow
def test_wrong_baud_on_a_pty_is_diagnosed():
    master, slave = os.openpty()
    stop = threading.Event()

    def garbage() -> None:  # what a MAVLink stream looks like at the wrong baud rate
        pattern = (
            bytes((i * 37 + 11) % 256 for i in range(64)).replace(b"\xfd", b"\x00").replace(b"\xfe", b"\x00")
        )
        while not stop.is_set():
            os.write(master, pattern)
            time.sleep(0.01)

    writer = threading.Thread(target=garbage, daemon=True)
    writer.start()
    try:
        vehicle = MavlinkVehicle(link={"url": os.ttyname(slave), "baud": 57600, "connect_timeout_s": 1.5})
        with pytest.raises(LinkError, match="wrong baud rate \\(57600\\)"):
            vehicle.start()
    finally:
        stop.set()
        writer.join()
        os.close(master)
        os.close(slave)


@pytest.mark.timeout(30)
@pytest.mark.slow
def test_vehicle_that_never_arms_reports_its_statustext():
    with rover_and_link(
        peer_kwargs={"never_arm": True}, arm=True, arming={"timeout_s": 2.0, "retry_s": 0.3}
    ) as (
        peer,
        vehicle,
    ):
        t0 = time.monotonic()
        with pytest.raises(ArmingError, match="FAILED.*PreArm: Hardware safety switch"):
            vehicle.start()
        assert time.monotonic() - t0 < 8.0
        assert not peer.armed


@pytest.mark.timeout(30)
@pytest.mark.slow
def test_never_arms_unless_configured():
    with rover_and_link() as (peer, vehicle):
        vehicle.start()
        vehicle.command(0.0, 0.5)
        time.sleep(0.3)
        assert not peer.armed and not vehicle.status().armed
        assert all(cmd != 400 for cmd, *_ in peer.log.commands)


@pytest.mark.timeout(20)
def test_signing_key_must_live_outside_the_repo(tmp_path):
    from vehicle_link.signing import SigningKeyError, load_key

    with pytest.raises(SigningKeyError, match="inside the repository"):
        load_key(key_file=__file__)
    with pytest.raises(SigningKeyError, match="NO_SUCH_KEY_VAR"):
        load_key(key_env="NO_SUCH_KEY_VAR")
    (tmp_path / "k").write_text("ab" * 32)
    assert load_key(key_file=str(tmp_path / "k")) == bytes([0xAB]) * 32
