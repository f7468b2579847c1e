"""The bridge's camera as MJPEG over HTTP, read for real by OpenCV's VideoCapture."""

from __future__ import annotations

import json
import threading
import time
import urllib.error
import urllib.request

import cv2
import numpy as np
import pytest

from sim.mjpeg_server import MjpegServer
from tests.test_sitl_bridge import NORTH, bridge_at  # noqa: F401 (fixture)

pytestmark = pytest.mark.timeout(120)


def open_capture(url: str) -> cv2.VideoCapture:
    """VideoCapture of an HTTP stream with open and read timeouts (never a silent hang)."""
    return cv2.VideoCapture(
        url, cv2.CAP_FFMPEG, [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, 5000, cv2.CAP_PROP_READ_TIMEOUT_MSEC, 5000]
    )


def test_opencv_reads_the_camera_stream_while_sitl_drives(bridge_at):  # noqa: F811
    bridge, sitl = bridge_at(NORTH, camera_port=0, camera_hz=10.0)
    stop = threading.Event()

    def drive() -> None:
        while not stop.is_set():
            sitl.frame(throttle=1800)

    sender = threading.Thread(target=drive, daemon=True)
    sender.start()
    try:
        capture = open_capture(bridge.camera.url)
        assert capture.isOpened()
        frames = []
        for _ in range(4):
            ok, image = capture.read()
            assert ok
            frames.append(image)
        capture.release()
    finally:
        stop.set()
        sender.join(timeout=10)
    assert all(f.shape == (72, 128, 3) and f.dtype == np.uint8 for f in frames)
    assert np.mean([f.std() for f in frames]) > 5  # a scene, not a blank frame
    sim_time = bridge.sim.time
    assert bridge.stats.camera_frames == pytest.approx(sim_time * 10 + 1, abs=1.5)  # 10 Hz of sim time


def test_stream_serves_published_frames_and_closes_with_a_client_attached():
    server = MjpegServer(port=0)
    image = np.zeros((48, 64, 3), np.uint8)
    image[:, :32] = (255, 0, 0)  # red left half (RGB)
    stop = threading.Event()

    def publish() -> None:
        while not stop.is_set():
            server.publish(image)
            time.sleep(0.05)

    publisher = threading.Thread(target=publish, daemon=True)
    publisher.start()
    try:
        with pytest.raises(urllib.error.HTTPError):
            urllib.request.urlopen(server.url.replace("stream.mjpg", "other"), timeout=5)
        capture = open_capture(server.url)
        ok, frame = capture.read()
        assert ok and frame.shape == (48, 64, 3)
        assert (
            frame[:, :32, 2].mean() > 200 and frame[:, :32, 0].mean() < 50
        )  # OpenCV's BGR: red in channel 2
    finally:
        stop.set()
        publisher.join(timeout=5)
        started = time.perf_counter()
        server.close()  # the capture is still attached
        assert time.perf_counter() - started < 3.0
    capture.release()


def test_the_http_server_names_its_endpoints_and_publishes_the_world(bridge_at):  # noqa: F811
    bridge, sitl = bridge_at(NORTH, camera_port=0)
    base = bridge.camera.url.rsplit("/", 1)[0]
    index = json.loads(urllib.request.urlopen(base + "/", timeout=5).read())
    assert set(index["endpoints"]) == {"/stream.mjpg", "/world.json"}
    world = json.loads(urllib.request.urlopen(base + "/world.json", timeout=5).read())
    assert (world["goal"]["x"], world["goal"]["y"]) == pytest.approx(bridge.sim.goal)
    assert (world["start"]["x"], world["start"]["y"]) == pytest.approx((0.0, 0.0), abs=0.05)
    origin = bridge.sim.gps.origin
    assert world["origin"] == {"lat": origin.lat, "lon": origin.lon, "alt": origin.alt}
    assert (world["goal"]["lat"], world["goal"]["lon"]) == pytest.approx(origin.to_latlon(*bridge.sim.goal))
    sitl.run(1800, throttle=1900)
    moved = json.loads(urllib.request.urlopen(base + "/world.json", timeout=5).read())
    assert moved["car"]["y"] > 0.5 and moved["start"] == world["start"], (
        "the car's pose is live, the start is not"
    )
    with pytest.raises(urllib.error.HTTPError, match="404"):
        urllib.request.urlopen(base + "/nothing", timeout=5)
