"""Open pymavlink connections from connection strings (udpin/udpout/udp/tcp/tcpin/serial) with clear errors."""

from __future__ import annotations

import os
import stat

os.environ.setdefault("MAVLINK20", "1")  # read by mavutil.set_dialect: speak MAVLink 2 (needed for signing)
from pymavlink import mavutil  # noqa: E402

from vehicle_link.errors import LinkError  # noqa: E402

NETWORK_SCHEMES = ("udpin:", "udpout:", "udp:", "udpbcast:", "tcp:", "tcpin:")
LOG_SUFFIXES = (".tlog", ".log", ".bin", ".raw", ".mavlink", ".csv")


def describe(url: str, baud: int) -> str:
    """Human description of a connection string for error messages."""
    return url if url.startswith(NETWORK_SCHEMES) else f"serial {url} at {baud} baud"


def _check_network(url: str) -> None:
    address = url.split(":", 1)[1]
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise LinkError(
            f"bad MAVLink connection string {url!r}: expected SCHEME:HOST:PORT, e.g. udpin:0.0.0.0:14550"
        )


def _check_serial(url: str) -> None:
    device = url.split(",", 1)[0]
    if device.lower().endswith(LOG_SUFFIXES):
        raise LinkError(f"{url!r} looks like a log file, not a live MAVLink link")
    if not os.path.exists(device):
        raise LinkError(
            f"serial device {device} does not exist (connection string {url!r}); is the telemetry radio/USB plugged in?"
        )
    if not stat.S_ISCHR(os.stat(device).st_mode):
        raise LinkError(
            f"{device} is not a character device (connection string {url!r}); expected a serial port"
        )


def open_connection(
    url: str, baud: int = 115200, source_system: int = 255, source_component: int = 190
) -> mavutil.mavfile:
    """A live pymavlink connection speaking MAVLink 2 as a ground station; LinkError with the reason otherwise."""
    if url.startswith(NETWORK_SCHEMES):
        _check_network(url)
    else:
        _check_serial(url)
        if "," in url:
            url, baud_text = url.split(",", 1)
            if not baud_text.isdigit():
                raise LinkError(f"bad baud rate {baud_text!r} in connection string")
            baud = int(baud_text)
    try:
        conn = mavutil.mavlink_connection(
            url,
            baud=baud,
            source_system=source_system,
            source_component=source_component,
            dialect="ardupilotmega",
            retries=1,
            reconnect_delay=0.5,
            autoreconnect=False,
        )
    except ConnectionRefusedError:
        raise LinkError(
            f"nothing accepts connections on {url} (connection refused): start the vehicle first; SITL "
            f"(ardurover) serves MAVLink on tcp:127.0.0.1:5760, MAVProxy forwards to udpin:0.0.0.0:14550; "
            f"set vehicle.link.url to match"
        ) from None
    except Exception as exc:  # socket, serial and value errors all mean "could not open"
        raise LinkError(f"cannot open MAVLink connection {describe(url, baud)}: {exc}") from exc
    if conn.WIRE_PROTOCOL_VERSION != "2.0":
        conn.close()
        raise LinkError(
            "pymavlink was loaded for MAVLink 1 before vehicle_link; set MAVLINK20=1 in the environment"
        )
    return conn
