"""A simulator's published world: its goal reaches the planner, and a SITL home off the sim's origin is refused."""

from __future__ import annotations

import socket
from dataclasses import asdict

import pytest
from rover_peer import free_port, rover_and_link

from offroad_types import GeoOrigin
from sim.mjpeg_server import MjpegServer
from vehicle_link.errors import LinkError


@pytest.fixture
def world_server():
    """An HTTP server publishing a world document the test sets; yields (set_world, url)."""
    server, doc = MjpegServer(port=0), {}
    server.add_document("/world.json", "the mission", lambda: doc)

    def set_world(goal, car, origin: GeoOrigin) -> None:
        doc.clear()
        doc.update(
            {
                "goal": {"x": goal[0], "y": goal[1]},
                "car": {"x": car[0], "y": car[1], "yaw": 0.0},
                "origin": asdict(origin),
            }
        )

    try:
        yield set_world, server.url.replace("/stream.mjpg", "/world.json")
    finally:
        server.close()


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_the_published_goal_is_the_observations_goal_in_the_published_frame(world_server):
    set_world, url = world_server
    with rover_and_link(origin=None, world_url=url) as (peer, vehicle):
        set_world((12.5, -3.0), (0.0, 0.0), peer.home)
        vehicle.start()
        obs = vehicle.observe()
        assert obs.goal_xy == (12.5, -3.0)
        assert vehicle.origin == peer.home and abs(obs.x) < 0.5 and abs(obs.y) < 0.5


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_a_vehicle_far_from_the_simulated_car_means_sitl_has_another_home(world_server):
    set_world, url = world_server
    with rover_and_link(origin=None, world_url=url) as (peer, vehicle):
        set_world((12.5, -3.0), (-40.0, 30.0), peer.home)
        with pytest.raises(
            LinkError, match=r"50 m from the simulated car.*--home 47\.397742,8\.545594,488,0"
        ):
            vehicle.start()


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_a_configured_origin_other_than_the_simulators_is_refused(world_server):
    set_world, url = world_server
    with rover_and_link(world_url=url) as (peer, vehicle):
        lat, lon = peer.home.to_latlon(0.0, 100.0)
        set_world((12.5, -3.0), (0.0, 0.0), GeoOrigin(lat, lon, peer.home.alt))
        with pytest.raises(LinkError, match="100 m from the simulator's GPS origin.*set vehicle.origin="):
            vehicle.start()


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_no_world_server_names_the_bridge():
    url = f"http://127.0.0.1:{free_port(socket.SOCK_STREAM)}/world.json"
    with rover_and_link(origin=None, world_url=url) as (peer, vehicle):
        with pytest.raises(
            LinkError, match="cannot read the world .*python -m sim.ardupilot_json.*vehicle.world_url=null"
        ):
            vehicle.start()
