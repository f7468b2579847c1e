"""The MAVLink link end to end against the Rover-like peer backed by the PyBullet racecar."""

from __future__ import annotations

import logging
import math
import socket
import subprocess
import threading
import time

import pytest
from programs import script
from pymavlink import mavutil
from rover_peer import drive_for, free_port, rover_and_link, wait_until

from vehicle_link import watchdog as wd
from vehicle_link.errors import LinkError
from vehicle_link.rover import ROVER_MODES

TRIM = 1500


def neutral_since(peer, t0: float) -> bool:
    """True when the newest override the peer got after t0 is neutral throttle."""
    recent = [o for o in peer.log.overrides if o[0] >= t0]
    return bool(recent) and recent[-1][3] == TRIM


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_connect_arm_drive_telemetry_in_enu_and_tlog(tmp_path):
    tlog = tmp_path / "run.tlog"
    with rover_and_link(arm=True, tlog=str(tlog)) as (peer, vehicle):
        vehicle.start()
        status = vehicle.status()
        assert status.armed and status.mode == "MANUAL" and peer.armed
        assert set(vehicle.interval_results.values()) == {"ACCEPTED"}
        t0 = time.monotonic()
        drive_for(vehicle, 3.0, steer=0.0, throttle=0.6)
        obs, truth = vehicle.observe(), peer.truth()
        # the racecar started at (0, 0) facing east: it moved east by metres
        assert truth.position[0] > 2.0
        assert obs.x == pytest.approx(truth.position[0], abs=0.5)
        assert obs.y == pytest.approx(truth.position[1], abs=0.5)
        assert abs(math.remainder(obs.yaw - truth.yaw, 2 * math.pi)) < 0.15
        assert obs.speed > 0.5
        assert obs.lat is not None and obs.lon is not None
        stream = [o for o in peer.log.overrides if t0 + 1.0 <= o[0] <= t0 + 2.0]
        assert len(stream) >= 10, "RC overrides must arrive at >= 10 Hz"
        assert {o[1] for o in stream} == {255}
        samples = []
        for _ in range(20):
            vehicle.command(0.0, 0.0)
            samples.append(vehicle.observe().accel[2])
            time.sleep(0.05)
        assert sum(samples) / len(samples) == pytest.approx(9.8, abs=2.5)  # body FLU specific force: +g up
    assert not peer.armed, "close() disarms what it armed"
    assert peer.rc_input(1) is None and peer.rc_input(3) is None, "close() releases the overrides"

    types = {}
    log = mavutil.mavlink_connection(str(tlog))
    while (msg := log.recv_match()) is not None:
        types.setdefault(msg.get_type(), set()).add(msg.get_srcSystem())
    assert types["HEARTBEAT"] == {1, 255}  # received and sent
    assert types["RC_CHANNELS_OVERRIDE"] == {255}
    assert {"GLOBAL_POSITION_INT", "ATTITUDE", "SCALED_IMU", "COMMAND_ACK", "COMMAND_LONG"} <= set(types)
    dump = subprocess.run(
        [script("mavlogdump.py"), "--types", "COMMAND_ACK", str(tlog)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert dump.returncode == 0 and "COMMAND_ACK" in dump.stdout


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_heartbeat_loss_goes_neutral_and_waits_for_resume():
    with rover_and_link(arm=True, watchdog={"heartbeat_timeout_s": 1.0, "resume_healthy_s": 0.5}) as (
        peer,
        vehicle,
    ):
        vehicle.start()
        drive_for(vehicle, 1.0, 0.0, 0.6)
        assert peer.rc_input(3) > TRIM
        peer.muted = True
        t_loss = time.monotonic()
        end = t_loss + 3.0
        while time.monotonic() < end:
            sent = time.monotonic()
            vehicle.command(0.0, 0.6)
            time.sleep(0.05)
            # what came out since this command: the planner keeps asking for throttle, the link sends neutral
            if neutral_since(peer, sent) and vehicle.status().watchdog == wd.LINK_LOST:
                break
        elapsed = time.monotonic() - t_loss
        assert vehicle.status().watchdog == wd.LINK_LOST and not vehicle.status().link_healthy
        last_heartbeat = vehicle.telemetry.times["HEARTBEAT"]
        first_neutral = min(o[0] for o in peer.log.overrides if o[0] > last_heartbeat and o[3] == TRIM)
        assert first_neutral - last_heartbeat < 1.0 + 0.3, (
            "neutral within the 1 s heartbeat timeout (+ scheduling)"
        )
        assert elapsed < 1.0 + 0.25 + 0.75, f"neutral {elapsed:.2f} s after the vehicle went silent"
        assert peer.rc_input(3) == TRIM

        peer.muted = False
        assert wait_until(lambda: vehicle.status().link_healthy, 2.0) is not None
        assert vehicle.command(0.0, 0.6) is False, "no resume by itself"
        assert vehicle.status().watchdog == wd.AWAITING_RESUME
        assert wait_until(lambda: vehicle.status().can_resume, 2.0) is not None
        assert vehicle.resume()
        drive_for(vehicle, 0.3, 0.0, 0.6)
        assert peer.rc_input(3) > TRIM


def freeze_when_arming(peer, seconds: float) -> threading.Thread:
    """Mute the peer (a SITL whose physics froze) `seconds` from its first arm request; returns the thread, which
    records (mute, unmute) times in its `window`."""

    def run() -> None:
        if wait_until(lambda: peer.log.arm_requests, 20.0) is None:
            return
        peer.muted = True
        thread.window = [time.monotonic()]
        time.sleep(seconds)
        peer.muted = False
        thread.window.append(time.monotonic())

    thread = threading.Thread(target=run, daemon=True)
    thread.window = []
    thread.start()
    return thread


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_a_link_loss_while_waiting_to_arm_is_waited_out_and_the_run_drives(caplog):
    caplog.set_level(logging.INFO, logger="vehicle_link.mavlink")
    peer_kwargs = {"prearm_s": 3.0, "prearm_text": "PreArm: Accels inconsistent"}
    with rover_and_link(
        peer_kwargs=peer_kwargs, arm=True, arming={"retry_s": 0.3}, watchdog={"resume_healthy_s": 0.5}
    ) as (
        peer,
        vehicle,
    ):
        freeze = freeze_when_arming(peer, 1.8)
        vehicle.start()
        freeze.join()
        muted, unmuted = freeze.window
        assert peer.armed and vehicle.status().watchdog == wd.WAITING, "not latched: the run can drive"
        lost = muted + 1.0 + 0.3  # heartbeat timeout, plus scheduling
        assert not [t for t in peer.log.arm_requests if lost < t < unmuted + 0.5 - 0.05], (
            "no arming into a lost link"
        )
        drive_for(vehicle, 1.0, 0.0, 0.6)
        assert peer.rc_input(3) > TRIM and peer.truth().position[0] > 0.1
    assert "before any command was sent; waiting for it before arming" in caplog.text
    assert "heartbeat back and healthy" in caplog.text


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_a_link_that_stays_lost_before_arming_ends_without_arming():
    with rover_and_link(
        peer_kwargs={"prearm_s": 3.0}, arm=True, arming={"retry_s": 0.3}, link={"connect_timeout_s": 2.0}
    ) as (
        peer,
        vehicle,
    ):
        freeze_when_arming(peer, 30.0)
        with pytest.raises(
            LinkError, match="lost its heartbeat during start-up .*nothing was driven or armed"
        ):
            vehicle.start()
        assert not peer.armed and all(o[3] in (0, TRIM) for o in peer.log.overrides)


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_negative_throttle_arrives_below_trim_brakes_harder_than_neutral_then_reverses():
    def forward_speed() -> float:
        truth = peer.truth()
        return float(truth.velocity[0] * math.cos(truth.yaw) + truth.velocity[1] * math.sin(truth.yaw))

    def slowing(throttle: float, seconds: float = 0.4) -> tuple[float, float]:
        """(speed before, speed after `seconds` under `throttle`) from the speed full throttle reaches in 1.5 s."""
        drive_for(vehicle, 1.5, 0.0, 1.0)
        v0 = forward_speed()
        drive_for(vehicle, seconds, 0.0, throttle)
        return v0, forward_speed()

    # MOT_SLEWRATE 0: the servo output follows the input at once, so the brake shows from the first tick
    with rover_and_link(peer_kwargs={"params": {"MOT_SLEWRATE": 0}}, arm=True) as (peer, vehicle):
        vehicle.start()
        neutral = slowing(0.0)
        assert peer.rc_input(3) == TRIM
        braking = slowing(-1.0)
        assert peer.rc_input(3) == 1000, "full brake is RC3 min, below trim"
        # in the same 0.4 s the full brake takes more speed off than the drag brake (4 m/s^2) alone; the margin is
        # small against a loaded machine's tick jitter on the real-time link, so speeds lost, not rates, are compared
        assert min(neutral[0], braking[0]) > 1.5 and neutral[0] - neutral[1] > 0.5, (neutral, braking)
        assert braking[0] - braking[1] > neutral[0] - neutral[1] + 0.15, (neutral, braking)
        drive_for(vehicle, 2.5, 0.0, -0.4)  # standing: the ESC reverses, slowly
        assert peer.rc_input(3) == 1470 - math.ceil(0.4 * 470)
        assert -1.5 < forward_speed() < -0.1
    assert not peer.armed


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_planner_stall_goes_neutral_and_nan_is_refused():
    with rover_and_link(arm=True, throttle_cap=0.5, watchdog={"planner_deadline_s": 0.3}) as (peer, vehicle):
        vehicle.start()
        drive_for(vehicle, 0.5, 0.0, 0.8)
        assert peer.rc_input(3) == 1765, (
            "throttle capped at 0.5 -> past SITL's RC3 deadzone: 1530 + 0.5 * 470"
        )
        t_stall = time.monotonic()
        took = wait_until(lambda: peer.rc_input(3) == TRIM, 1.5)
        assert took is not None and took < 0.3 + 0.4
        assert vehicle.status().watchdog == wd.PLANNER_STALE

        assert vehicle.command(float("nan"), 0.5) is False
        assert vehicle.command(0.0, float("inf")) is False
        assert vehicle.status().refused_commands == 2
        time.sleep(0.2)
        assert peer.rc_input(3) == TRIM and all(
            o[3] == TRIM for o in peer.log.overrides if o[0] > t_stall + 0.3
        )

        assert vehicle.command(-3.0, 0.25) is True  # clamped: full right is steer -1 -> RC1 max
        assert vehicle.status().clamped_commands == 1
        assert (
            wait_until(lambda: peer.rc_input(1) == 2000 and peer.rc_input(3) == 1648, 0.5) is not None
        )  # 1530 + ceil(117.5)


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_failsafe_hold_and_geofence():
    with rover_and_link(
        arm=True, geofence_radius_m=4.0, watchdog={"planner_deadline_s": 0.3, "failsafe_hold": True}
    ) as (
        peer,
        vehicle,
    ):
        vehicle.start()
        drive_for(vehicle, 0.3, 0.0, 0.5)
        assert wait_until(lambda: peer.mode == ROVER_MODES["HOLD"], 1.5) is not None, "planner stall -> HOLD"
        drive_for(vehicle, 0.3, 0.0, 0.5)
        assert wait_until(lambda: peer.mode == ROVER_MODES["MANUAL"], 1.5) is not None, (
            "fresh commands -> back to MANUAL"
        )
        end = time.monotonic() + 10.0
        while vehicle.status().watchdog != wd.GEOFENCE and time.monotonic() < end:
            vehicle.command(0.0, 0.6)
            time.sleep(0.1)
        assert vehicle.status().watchdog == wd.GEOFENCE
        assert wait_until(lambda: peer.rc_input(3) == TRIM, 0.5) is not None
        assert not vehicle.resume(), "a geofence breach never resumes"


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_signing_same_key_accepted(tmp_path, monkeypatch):
    key = bytes(range(32))
    monkeypatch.setenv("TEST_MAVLINK_KEY", key.hex())
    with rover_and_link(
        peer_kwargs={"signing_key": key}, arm=True, link={"signing_key_env": "TEST_MAVLINK_KEY"}
    ) as (
        peer,
        vehicle,
    ):
        vehicle.start()
        drive_for(vehicle, 0.5, 0.0, 0.5)
        assert peer.armed and peer.rc_input(3) == 1765
        assert peer.log.rejected_signature == 0 and peer.conn.mav.signing.goodsig_count > 10
        assert vehicle.counters["bad_signature"] == 0


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_signing_wrong_key_rejected(tmp_path):
    key_file = tmp_path / "mav.key"
    key_file.write_text("correct horse battery staple")
    with rover_and_link(
        peer_kwargs={"signing_key": b"\x07" * 32},
        arm=True,
        link={"signing_key_file": str(key_file), "connect_timeout_s": 2.0},
    ) as (peer, vehicle):
        with pytest.raises(LinkError, match="signature"):
            vehicle.start()
        assert peer.log.rejected_signature > 0
        assert not peer.armed and peer.log.overrides == [] and peer.log.commands == []


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_unsigned_link_rejected_by_signing_vehicle():
    with rover_and_link(
        peer_kwargs={"signing_key": b"\x05" * 32},
        arm=True,
        link={"connect_timeout_s": 2.0, "ack_timeout_s": 0.5},
    ) as (peer, vehicle):
        with pytest.raises(LinkError, match="acknowledged no"):
            vehicle.start()
        assert peer.log.rejected_signature > 0
        assert peer.log.overrides == [] and not peer.armed


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_messages_from_other_systems_are_ignored():
    with rover_and_link() as (peer, vehicle):
        vehicle.start()
        port = int(vehicle.url.rsplit(":", 1)[1])
        rogue = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=7, source_component=1, dialect="ardupilotmega"
        )
        try:
            for _ in range(5):
                rogue.mav.heartbeat_send(10, 3, 128 | 1, 4, 4)
                rogue.mav.global_position_int_send(0, 470000000, 80000000, 0, 0, 0, 0, 0, 0)
                time.sleep(0.02)
        finally:
            rogue.close()
        time.sleep(0.3)
        obs, status = vehicle.observe(), vehicle.status()
        assert abs(obs.x) < 1.0 and abs(obs.y) < 1.0
        assert not status.armed and status.mode == "MANUAL"
        assert vehicle.counters["ignored_other_system"] >= 10 and 7 in vehicle.other_systems


@pytest.mark.timeout(30)
@pytest.mark.slow
def test_peer_honours_sysid_my_gcs_and_rc_override_time():
    port = free_port()
    from rover_peer import RoverPeer

    with RoverPeer(f"udpin:127.0.0.1:{port}", rc_override_time_s=0.5) as peer:
        for sysid, expected in ((200, None), (255, 1600)):
            gcs = mavutil.mavlink_connection(
                f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=190, dialect="ardupilotmega"
            )
            gcs.mav.rc_channels_override_send(1, 1, 65535, 65535, 1600, *([65535] * 15))
            time.sleep(0.1)
            gcs.close()
            assert peer.rc_input(3) == expected
        assert peer.log.ignored_overrides == 1
        took = wait_until(lambda: peer.rc_input(3) is None, 1.0)
        assert took is not None and took < 0.5


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_a_frozen_autopilot_over_tcp_goes_neutral_within_the_heartbeat_timeout():
    port = free_port(socket.SOCK_STREAM)
    with rover_and_link(peer_url=f"tcpin:127.0.0.1:{port}", link_url=f"tcp:127.0.0.1:{port}", arm=True) as (
        peer,
        vehicle,
    ):
        vehicle.start()
        drive_for(vehicle, 1.0, 0.0, 0.6)
        assert peer.rc_input(3) > TRIM
        peer.muted = True  # SITL stopped (SIGSTOP): nothing more comes over the socket
        t_loss = time.monotonic()
        while vehicle.status().watchdog != wd.LINK_LOST and time.monotonic() - t_loss < 3.0:
            vehicle.command(0.0, 0.6)
            time.sleep(0.05)
        last_heartbeat = vehicle.telemetry.times["HEARTBEAT"]
        assert wait_until(lambda: neutral_since(peer, last_heartbeat), 0.5) is not None
        first_neutral = min(o[0] for o in peer.log.overrides if o[0] > last_heartbeat and o[3] == TRIM)
        assert first_neutral - last_heartbeat < 1.0 + 0.3
