"""Camera reader on a real video file: newest frame in RGB, frame age, and stale frames stopping the planner."""

from __future__ import annotations

import threading
import time

import cv2
import numpy as np
import pytest
from rover_peer import wait_until

from planner.planners.pursuit import PursuitPlanner
from vehicle_link.camera import CameraReader
from vehicle_link.mavlink import MavlinkVehicle


def write_video(path, frames: int = 10, fps: float = 20.0) -> None:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (64, 48))
    assert writer.isOpened()
    for i in range(frames):
        bgr = np.zeros((48, 64, 3), np.uint8)
        bgr[:, :, 2] = 200  # red in BGR
        bgr[:, : 6 * i] = 0
        writer.write(bgr)
    writer.release()


@pytest.mark.timeout(30)
@pytest.mark.slow
def test_file_camera_frames_age_and_planner_stop(tmp_path):
    video = tmp_path / "cam.avi"
    write_video(video)
    camera = CameraReader(str(video), width=32, height=24, reopen_s=10.0).start()
    try:
        assert wait_until(lambda: camera.latest()[0] is not None, 5.0) is not None
        frame, age = camera.latest()
        assert frame.shape == (24, 32, 3) and frame.dtype == np.uint8
        assert frame[..., 0].max() > 150 and frame[..., 2].max() < 60, "frames are RGB"
        assert age < 0.5
        assert wait_until(lambda: camera.latest()[1] > 1.6, 5.0) is not None, (
            "file ended: the frame goes stale"
        )
        planner = PursuitPlanner(goal=[30.0, 0.0], require_camera=True)
        from offroad_types import Observation

        obs = Observation(
            image=frame,
            timestamp=0.0,
            x=0.0,
            y=0.0,
            yaw=0.0,
            speed=0.0,
            accel=np.zeros(3),
            gyro=np.zeros(3),
            image_age=camera.latest()[1],
        )
        cmd, diag = planner.plan(obs)
        assert cmd.throttle == 0.0 and diag["status"] == "camera_lost"
    finally:
        camera.close()


@pytest.mark.timeout(30)
def test_missing_camera_gives_black_frames_of_infinite_age():
    camera = CameraReader("/nonexistent/camera.mp4", reopen_s=0.1).start()
    time.sleep(0.3)
    frame, age = camera.latest()
    camera.close()
    assert frame is None and age == float("inf") and camera.failures >= 1
    obs = MavlinkVehicle(image_width=8, image_height=6, link={"url": "udpin:127.0.0.1:1"}).observe()
    assert obs.image.shape == (6, 8, 3) and obs.image_age == float("inf")


@pytest.mark.timeout(40)
def test_mjpeg_stream_from_the_sitl_bridge_server():
    from sim.mjpeg_server import MjpegServer

    server = MjpegServer(host="127.0.0.1", port=0)
    stop = threading.Event()

    def publish() -> None:
        rgb = np.zeros((72, 128, 3), np.uint8)
        rgb[..., 1] = 220  # green
        while not stop.is_set():
            server.publish(rgb)
            time.sleep(0.05)

    publisher = threading.Thread(target=publish, daemon=True)
    publisher.start()
    camera = CameraReader(server.url, width=128, height=72, reopen_s=0.5).start()
    try:
        assert wait_until(lambda: camera.latest()[0] is not None, 20.0) is not None
        frame, age = camera.latest()
        assert frame.shape == (72, 128, 3) and frame[..., 1].mean() > 180 and age < 1.0
    finally:
        camera.close()
        stop.set()
        publisher.join()
        server.close()
