"""The RC mapping comes from the vehicle: read at connect, sent past its deadzone, refused when it cannot work."""

from __future__ import annotations

import logging
import socket
import time

import pytest
from rover_peer import FIRMWARE_46, FIRMWARE_47, drive_for, free_port, rover_and_link
from rover_rc import ROVER_SITL_PARAMS, STEER_HIGH, THROTTLE_HIGH, control_in

from vehicle_link.errors import LinkError
from vehicle_link.firmware import FirmwareVersion
from vehicle_link.mavlink import MavlinkVehicle
from vehicle_link.pwm import ChannelMap

SITL_THROTTLE = ChannelMap(3, 1000, 1500, 2000, dz=30)
SITL_STEER = ChannelMap(1, 1000, 1500, 2000, dz=30)


def arrives(channel: ChannelMap, value: float, params: dict, high: int) -> float:
    """What ArduPilot reads from the PWM the link sends for `value`, as a fraction of full scale."""
    return control_in(params, channel.channel, channel.to_pwm(value), high) / high


def test_every_throttle_and_small_steering_arrive_through_the_deadzone():
    for k in range(1, 101):
        v = k / 100
        assert arrives(SITL_THROTTLE, v, ROVER_SITL_PARAMS, THROTTLE_HIGH) == pytest.approx(v, abs=0.011)
    for v in (0.001, 0.01, 0.05, 0.075, 0.3, 1.0):
        assert arrives(SITL_STEER, v, ROVER_SITL_PARAMS, STEER_HIGH) == pytest.approx(v, abs=0.002)
        assert arrives(SITL_STEER, -v, ROVER_SITL_PARAMS, STEER_HIGH) == pytest.approx(-v, abs=0.002)
    assert arrives(SITL_THROTTLE, 0.0, ROVER_SITL_PARAMS, THROTTLE_HIGH) == 0.0


def test_a_guessed_mapping_loses_throttle_and_small_steering():
    guessed_throttle, guessed_steer = ChannelMap(3, 1100, 1500, 1900), ChannelMap(1, 1100, 1500, 1900)
    assert arrives(guessed_throttle, 0.3, ROVER_SITL_PARAMS, THROTTLE_HIGH) == pytest.approx(0.19)
    assert arrives(guessed_throttle, 0.5, ROVER_SITL_PARAMS, THROTTLE_HIGH) == pytest.approx(0.36)
    assert arrives(guessed_steer, 0.07, ROVER_SITL_PARAMS, STEER_HIGH) == 0.0


def test_reversed_channel_and_odd_ranges_map_both_ways():
    params = {
        **ROVER_SITL_PARAMS,
        "RC1_MIN": 1100,
        "RC1_TRIM": 1520,
        "RC1_MAX": 1900,
        "RC1_REVERSED": 1,
        "RC1_DZ": 40,
    }
    channel = ChannelMap(1, 1100, 1520, 1900, reversed=True, dz=40)
    for v in (-1.0, -0.4, -0.02, 0.02, 0.4, 1.0):
        assert arrives(channel, v, params, STEER_HIGH) == pytest.approx(v, abs=0.002)
    assert channel.to_value(channel.to_pwm(0.37)) == pytest.approx(0.37, abs=0.003)
    with pytest.raises(ValueError, match="deadzone"):
        ChannelMap(3, 1000, 1500, 2000, dz=300)


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_link_drives_with_the_vehicles_mapping_and_logs_it(caplog):
    odd = {
        "RC1_MIN": 1100,
        "RC1_TRIM": 1520,
        "RC1_MAX": 1900,
        "RC1_REVERSED": 1,
        "RC1_DZ": 40,
        "RC3_MIN": 1050,
        "RC3_TRIM": 1480,
        "RC3_MAX": 1950,
        "RC3_DZ": 20,
    }
    caplog.set_level(logging.INFO, logger="vehicle_link.mavlink")
    with rover_and_link(peer_kwargs={"params": odd}, arm=True) as (peer, vehicle):
        vehicle.start()
        assert vehicle.settings.source == "vehicle"
        assert vehicle.steer_map == ChannelMap(1, 1100, 1520, 1900, reversed=True, dz=40)
        assert vehicle.throttle_map == ChannelMap(3, 1050, 1480, 1950, dz=20)
        drive_for(vehicle, 1.5, steer=0.04, throttle=0.3)  # MOT_SLEWRATE 100 %/s: 0.3 within 0.3 s
        # the project's steer is positive left, ArduPilot's positive right
        assert control_in(peer.params, 1, peer.rc_input(1), STEER_HIGH) == pytest.approx(
            -0.04 * STEER_HIGH, abs=5
        )
        assert peer.manual.throttle == pytest.approx(30, abs=1)
    assert "RC mapping from the vehicle: steering RC1 1100/1520/1900 dz 40 reversed" in caplog.text
    assert "SYSID_MYGCS=255" in caplog.text and "FS_GCS_ENABLE=0" in caplog.text


def test_flight_sw_version_decodes_as_ardupilot_packs_it():
    assert str(FirmwareVersion.decode(0x04070000)) == "4.7.0-dev"
    assert FirmwareVersion.decode(0x040602FF).as_dict() == {
        "version": "4.6.2",
        "major": 4,
        "minor": 6,
        "patch": 2,
        "type": "official",
    }
    assert str(FirmwareVersion.decode(0x04050380)) == "4.5.3-beta"
    assert FirmwareVersion.decode(0x04070000).mav_names and not FirmwareVersion.decode(0x040602FF).mav_names


# (firmware, answers the version request, seconds after boot before it answers parameter reads)
GENERATIONS = [
    (FIRMWARE_46, True, 0.0),
    (FIRMWARE_47, True, 2.5),
    (FIRMWARE_46, False, 0.0),
    (FIRMWARE_47, False, 0.0),
]


@pytest.mark.timeout(60)
@pytest.mark.parametrize(
    "firmware, answers_version, param_delay_s",
    GENERATIONS,
    ids=["4.6", "4.7-slow-boot", "4.6-no-version", "4.7-no-version"],
)
@pytest.mark.slow
def test_the_link_reads_each_generations_names_and_drives(caplog, firmware, answers_version, param_delay_s):
    caplog.set_level(logging.INFO, logger="vehicle_link.mavlink")
    peer_kwargs = {
        "firmware": firmware,
        "answer_version": answers_version,
        "param_delay_s": param_delay_s,
        "params": {"RC3_TRIM": 1520},
    }
    gcs_name = "MAV_GCS_SYSID" if firmware >= (4, 7) else "SYSID_MYGCS"
    with rover_and_link(
        peer_kwargs=peer_kwargs, arm=True, rc={"param_timeout_s": 1.0}, link={"ack_timeout_s": 0.5}
    ) as (
        peer,
        vehicle,
    ):
        t0 = time.monotonic()
        vehicle.start()
        assert vehicle.settings.source == "vehicle" and vehicle.throttle_map.trim == 1520, (
            "the vehicle's mapping"
        )
        assert time.monotonic() - t0 >= param_delay_s, "waited for the booting vehicle"
        assert vehicle.settings.values[gcs_name] == 255
        other = "SYSID_MYGCS" if gcs_name == "MAV_GCS_SYSID" else "MAV_GCS_SYSID"
        assert other not in vehicle.settings.values
        drive_for(vehicle, 0.5, 0.0, 0.3)
        assert peer.armed and peer.rc_input(3) > 1520 + 30
        version = ".".join(map(str, firmware[:3])) + ("-dev" if firmware[3] == 0 else "")
        assert vehicle.firmware == (
            {
                "version": version,
                "major": firmware[0],
                "minor": firmware[1],
                "patch": firmware[2],
                "type": "dev" if firmware[3] == 0 else "official",
                "git": "3e5f7a9c",
            }
            if answers_version
            else None
        )
    assert f"{gcs_name}=255" in caplog.text
    if answers_version:
        assert f"runs ArduPilot {version}" in caplog.text
    else:
        assert "sent no AUTOPILOT_VERSION" in caplog.text and f"({gcs_name})" in caplog.text


@pytest.mark.timeout(60)
@pytest.mark.parametrize(
    "answers_version, seen",
    [(True, "ArduPilot 4.7.0-dev"), (False, "an unknown firmware version")],
    ids=["4.7", "no-version"],
)
@pytest.mark.slow
def test_a_parameter_under_neither_name_is_an_error_naming_both(answers_version, seen):
    peer_kwargs = {"firmware": FIRMWARE_47, "answer_version": answers_version}
    with rover_and_link(
        peer_kwargs=peer_kwargs, arm=True, rc={"param_timeout_s": 0.6}, link={"ack_timeout_s": 0.5}
    ) as (
        peer,
        vehicle,
    ):
        del peer.params["MAV_GCS_SYSID"]
        with pytest.raises(LinkError) as error:
            vehicle.start()
        message = str(error.value)
        assert seen in message and "radio" not in message
        assert (
            "neither MAV_GCS_SYSID nor SYSID_MYGCS"
            if answers_version
            else "neither SYSID_MYGCS nor MAV_GCS_SYSID"
        ) in message
        assert not peer.armed


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_a_vehicle_that_answers_no_parameter_reads_is_driven_with_the_configured_channels(caplog):
    configured = {"channel": 3, "min": 1000, "trim": 1500, "max": 2000, "dz": 30}
    with rover_and_link(
        peer_kwargs={"answer_params": False},
        arm=True,
        rc={"param_timeout_s": 0.5, "throttle": configured},
        link={"connect_timeout_s": 1.5},
    ) as (peer, vehicle):
        vehicle.start()
        assert vehicle.settings.source == "config" and vehicle.throttle_map == ChannelMap(**configured)
        drive_for(vehicle, 0.3, 0.0, 0.5)
        assert peer.rc_input(3) == 1765
    assert "answered no PARAM_REQUEST_READ" in caplog.text


@pytest.mark.timeout(60)
@pytest.mark.parametrize(
    "params, message, firmware",
    [
        (
            {"SYSID_MYGCS": 200},
            r"SYSID_MYGCS \(MAV_GCS_SYSID from 4.7\)=200 .*set vehicle.link.gcs_sysid=200 or SYSID_MYGCS=255",
            FIRMWARE_46,
        ),
        (
            {"MAV_GCS_SYSID": 200},
            r"MAV_GCS_SYSID \(SYSID_MYGCS before 4.7\)=200 .*set vehicle.link.gcs_sysid=200 or MAV_GCS_SYSID=255",
            FIRMWARE_47,
        ),
        ({"RC_OVERRIDE_TIME": 0}, "RC_OVERRIDE_TIME=0", FIRMWARE_46),
        ({"RCMAP_THROTTLE": 2}, "RCMAP_THROTTLE=2 .*rc.throttle.channel=2", FIRMWARE_47),
        ({"RC3_MIN": 1600}, "unusable RC3 settings", FIRMWARE_46),
    ],
    ids=["gcs_sysid", "gcs_sysid_4.7", "overrides_off", "rcmap_4.7", "range"],
)
@pytest.mark.slow
def test_settings_that_cannot_work_are_refused_before_any_override(params, message, firmware):
    with rover_and_link(peer_kwargs={"params": params, "firmware": firmware}, arm=True) as (peer, vehicle):
        with pytest.raises(LinkError, match=message):
            vehicle.start()
        assert not peer.armed and all(o[3] in (0, 1500) for o in peer.log.overrides), (
            "only the stop's neutral and release"
        )


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_parameters_that_do_not_all_arrive_are_refused():
    with rover_and_link(peer_kwargs={"params": {}}, arm=True, rc={"param_timeout_s": 0.6}) as (peer, vehicle):
        del peer.params["RC3_DZ"]
        with pytest.raises(LinkError, match="could not read RC3_DZ .*read_params=false"):
            vehicle.start()
        assert not peer.armed and all(o[3] in (0, 1500) for o in peer.log.overrides)


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_arming_waits_out_checks_that_clear_by_themselves(caplog):
    caplog.set_level(logging.INFO, logger="vehicle_link.mavlink")
    peer_kwargs = {"prearm_s": 2.5, "prearm_text": "PreArm: Accels inconsistent"}
    with rover_and_link(peer_kwargs=peer_kwargs, arm=True, arming={"timeout_s": 1.0, "retry_s": 0.3}) as (
        peer,
        vehicle,
    ):
        t0 = time.monotonic()
        vehicle.start()
        assert peer.armed and time.monotonic() - t0 >= 2.0
    assert caplog.text.count("vehicle not armed yet: PreArm: Accels inconsistent") == 1


@pytest.mark.timeout(20)
def test_a_refused_tcp_port_names_the_fix():
    port = free_port(socket.SOCK_STREAM)
    with pytest.raises(LinkError, match=f"nothing accepts connections on tcp:127.0.0.1:{port} .*SITL .*5760"):
        MavlinkVehicle(link={"url": f"tcp:127.0.0.1:{port}"}).start()
