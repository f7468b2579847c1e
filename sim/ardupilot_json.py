"""The PyBullet racecar as ArduPilot SITL's physics through SITL's JSON interface (`--model JSON`).

`python -m sim.ardupilot_json [--port 9002] [--world default] [--seed 0] [--camera-port 8090]
[--camera-hz 10]` listens for SITL's servo packets on UDP, steps the car by 1 / frame_rate per
packet (lockstep: SITL waits for exactly one reply per frame), answers with the car's IMU,
position, attitude and velocity in NED / FRD, and streams the onboard camera as MJPEG at
http://127.0.0.1:<camera-port>/stream.mjpg. Position is NED metres from the sim's ENU origin,
so SITL's --home must be the sim's GPS origin (conf/sim/default.yaml sensors.gps.origin).
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import socket
import sys
import threading
import time
from dataclasses import dataclass

from offroad_types import Command
from sim.mjpeg_server import MjpegServer
from sim.simulator import OffroadSim
from sim.sitl_frames import attitude_ned, enu_to_ned, flu_to_frd
from sim.sitl_lockstep import Lockstep
from sim.sitl_protocol import (
    ROVER_STEERING,
    ROVER_THROTTLE,
    ChannelMap,
    ProtocolError,
    SensorFrame,
    build_reply,
    drive_from_pwm,
    parse_servo_packet,
)

log = logging.getLogger(__name__)

GRIP_EVERY = 8  # physics steps between surface-grip updates, as OffroadSim.step does
HUMANS_EVERY_S = 0.05  # walking people are moved at 20 Hz of sim time


@dataclass
class BridgeStats:
    """Counters for the log and the benchmark."""

    frames: int = 0  # packets answered (duplicates included)
    duplicates: int = 0
    missed: int = 0
    restarts: int = 0
    dropped: int = 0  # datagrams that were not servo packets
    camera_frames: int = 0


class JsonBridge:
    """Serves one OffroadSim to SITL over UDP; optionally streams its camera. Not reentrant."""

    def __init__(
        self,
        sim: OffroadSim,
        world_seed: int = 0,
        episode_seed: int = 0,
        start: tuple[float, float, float] | None = None,
        host: str = "127.0.0.1",
        port: int = 9002,
        camera_port: int | None = 8090,
        camera_hz: float = 10.0,
        steering: ChannelMap = ROVER_STEERING,
        throttle: ChannelMap = ROVER_THROTTLE,
        steer_index: int = 0,
        throttle_index: int = 2,
    ):
        if camera_hz <= 0:
            raise ValueError(f"camera_hz must be positive, got {camera_hz}")
        self.sim, self.world_seed, self.episode_seed, self.start_pose = sim, world_seed, episode_seed, start
        self.steering, self.throttle = steering, throttle
        self.steer_index, self.throttle_index = steer_index, throttle_index
        self.camera_period = 1.0 / camera_hz
        self.stats = BridgeStats()
        self.lockstep = Lockstep(sim.physics_dt)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.settimeout(0.2)  # how often the loop looks at the stop flag
        self.camera = MjpegServer(host="127.0.0.1", port=camera_port) if camera_port is not None else None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._reply = b""
        self._pose = (0.0, 0.0, 0.0)
        self._reset_sim()
        if self.camera is not None:
            self.camera.add_document(
                "/world.json",
                "the mission: goal, start and car pose in local ENU metres, the GPS "
                "origin (SITL's --home), world and episode seeds",
                self.world_info,
            )

    @property
    def port(self) -> int:
        """The bound UDP port (useful when constructed with port 0)."""
        return self.sock.getsockname()[1]

    # ---- lifecycle -------------------------------------------------------------------------
    def serve_forever(self) -> None:
        """Answer packets until stop() is called (or a signal sets the stop flag)."""
        while not self._stop.is_set():
            try:
                data, address = self.sock.recvfrom(512)
            except TimeoutError:
                continue
            except OSError:
                if self._stop.is_set():
                    break
                raise
            reply = self.handle(data)
            if reply is not None:
                self.sock.sendto(reply, address)

    def start(self) -> JsonBridge:
        """Serve from a background thread (tests, benchmarks)."""
        self._thread = threading.Thread(target=self.serve_forever, name="sitl-json-bridge", daemon=True)
        self._thread.start()
        return self

    def wait(self, timeout_s: float) -> bool:
        """Wait up to timeout_s for the serving thread to end; True while it is still serving."""
        if self._thread is None:
            return False
        self._thread.join(timeout=timeout_s)
        return self._thread.is_alive()

    def stop(self) -> None:
        """Ask the serving loop to end (safe from signal handlers and other threads)."""
        self._stop.set()

    def close(self) -> None:
        """Stop serving, join the thread, close the socket, the camera stream and the sim."""
        self.stop()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.sock.close()
        if self.camera is not None:
            self.camera.close()
        self.sim.close()

    # ---- one packet ------------------------------------------------------------------------
    def handle(self, data: bytes) -> bytes | None:
        """The reply to one datagram, or None (logged) when it is not a servo packet."""
        try:
            packet = parse_servo_packet(data)
        except ProtocolError as err:
            self.stats.dropped += 1
            log.warning("dropped a datagram: %s", err)
            return None
        step = self.lockstep.advance(packet.frame_count, packet.frame_rate)
        self.stats.frames += 1
        if step.kind == "duplicate":
            self.stats.duplicates += 1
            return self._reply
        if step.kind == "restart":
            self.stats.restarts += 1
            log.info("frame_count went back to %d: SITL restarted, resetting the sim", packet.frame_count)
            self._reset_sim()
        if step.missed > 0:
            self.stats.missed += step.missed
            log.debug("%d SITL frames missed before %d", step.missed, packet.frame_count)
        if step.rate_changed:
            log.info("SITL frame rate is now %d Hz", packet.frame_rate)
        command = drive_from_pwm(
            packet.pwm, self.steering, self.throttle, self.steer_index, self.throttle_index
        )
        self._step_physics(command, step.n_steps)
        try:
            self._reply = build_reply(self.sensor_frame(step.timestamp))
        except ValueError as err:
            log.error("physics produced a non-finite state (%s); resetting the sim", err)
            self._reset_sim()
            self._reply = build_reply(self.sensor_frame(step.timestamp))
        return self._reply

    def world_info(self) -> dict:
        """The mission as a ground station would get it: goal, start, the car now, and the frame's GPS origin.

        Read from values the serving thread keeps, so HTTP threads never touch the physics client.
        """
        (gx, gy), (sx, sy, syaw), (cx, cy, cyaw) = self._goal, self._start, self._pose
        origin = self.sim.gps.origin
        glat, glon = origin.to_latlon(gx, gy)
        return {
            "world_seed": self.world_seed,
            "episode_seed": self.episode_seed,
            "time": round(self.sim.time, 3),
            "origin": {"lat": origin.lat, "lon": origin.lon, "alt": origin.alt},
            "goal": {"x": gx, "y": gy, "lat": glat, "lon": glon},
            "start": {"x": sx, "y": sy, "yaw": syaw},
            "car": {"x": cx, "y": cy, "yaw": cyaw},
            "frame": "local ENU metres from origin (x east, y north), yaw rad counter-clockwise from east",
        }

    def sensor_frame(self, timestamp: float) -> SensorFrame:
        """The car's true state converted to what SITL expects (NED world, FRD body)."""
        state = self.sim.car_state()
        self._pose = (float(state.position[0]), float(state.position[1]), float(state.yaw))
        return SensorFrame(
            timestamp,
            flu_to_frd(state.gyro),
            flu_to_frd(state.accel),
            enu_to_ned(state.position),
            attitude_ned(state.quaternion),
            enu_to_ned(state.velocity),
        )

    # ---- internals -------------------------------------------------------------------------
    def _reset_sim(self) -> None:
        self.sim.reset(self.world_seed, self.episode_seed, start=self.start_pose)
        state = self.sim.car_state()
        self._goal = (float(self.sim.goal[0]), float(self.sim.goal[1]))
        self._start = self._pose = (float(state.position[0]), float(state.position[1]), float(state.yaw))
        if abs(state.roll) > 0.5 or abs(state.pitch) > 0.5:
            log.warning(
                "the car settled at roll %.0f deg, pitch %.0f deg at (%.1f, %.1f): it may not drive; "
                "try another --episode-seed or a --start pose",
                math.degrees(state.roll),
                math.degrees(state.pitch),
                state.position[0],
                state.position[1],
            )
        self._physics_steps = 0
        self._next_humans = HUMANS_EVERY_S
        self._next_camera = 0.0
        self._render_if_due()

    def _step_physics(self, command: Command, n_steps: int) -> None:
        for _ in range(n_steps):
            self.sim.step_physics(command, update_grip=self._physics_steps % GRIP_EVERY == 0)
            self._physics_steps += 1
        if self.sim.time >= self._next_humans:
            self.sim.world.update_humans(self.sim.time)
            self._next_humans += HUMANS_EVERY_S
        self._render_if_due()

    def _render_if_due(self) -> None:
        if self.camera is None or self.sim.time + 1e-9 < self._next_camera:
            return
        image = self.sim.camera.render(self.sim.car_state(), self.sim.world.light_direction, self.sim.rng)
        self.camera.publish(image)
        self.stats.camera_frames += 1
        self._next_camera = (math.floor(self.sim.time / self.camera_period + 1e-6) + 1) * self.camera_period


def _channel(text: str) -> ChannelMap:
    """Parse 'min,trim,max[,reversed]' (reversed: 0/1)."""
    parts = [int(p) for p in text.split(",")]
    if len(parts) not in (3, 4) or not parts[0] < parts[1] < parts[2]:
        raise argparse.ArgumentTypeError(
            f"expected min,trim,max[,reversed] with min < trim < max, got {text!r}"
        )
    return ChannelMap(parts[0], parts[1], parts[2], bool(parts[3]) if len(parts) == 4 else False)


def build_parser() -> argparse.ArgumentParser:
    """Command-line options of the bridge."""
    ap = argparse.ArgumentParser(prog="python -m sim.ardupilot_json", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--host", default="127.0.0.1", help="UDP address to listen on (0.0.0.0 for SITL on another host)"
    )
    ap.add_argument("--port", type=int, default=9002, help="UDP port SITL sends servo packets to")
    ap.add_argument("--world", default="default", help="conf/world/<name>.yaml")
    ap.add_argument("--seed", type=int, default=0, help="world seed")
    ap.add_argument(
        "--episode-seed", type=int, default=0, help="episode seed (start pose jitter, sensor noise)"
    )
    ap.add_argument(
        "--start",
        type=float,
        nargs=3,
        metavar=("X", "Y", "YAW"),
        help="start pose in local ENU (m, m, rad from east); default: the world's start",
    )
    ap.add_argument(
        "--physics-hz",
        type=int,
        default=None,
        help="physics rate; default: the sim's own (conf/sim/default.yaml physics_hz, 240), the car the "
        "models were trained on, whatever SITL's SIM_RATE_HZ (1200 by default)",
    )
    ap.add_argument(
        "--camera-port", type=int, default=8090, help="MJPEG HTTP port on 127.0.0.1; -1 disables it"
    )
    ap.add_argument("--camera-hz", type=float, default=10.0, help="camera frames per second of sim time")
    ap.add_argument(
        "--steering",
        type=_channel,
        default=ROVER_STEERING,
        help="SERVO1 min,trim,max[,reversed]; reversed=1 by default (Rover: above trim = right)",
    )
    ap.add_argument(
        "--throttle", type=_channel, default=ROVER_THROTTLE, help="SERVO3 min,trim,max[,reversed]"
    )
    ap.add_argument("--stats-s", type=float, default=10.0, help="seconds between frame-rate log lines")
    ap.add_argument("--log-level", default="INFO")
    return ap


def main(argv: list[str] | None = None) -> None:
    """Run the bridge until SIGINT / SIGTERM."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=args.log_level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )
    from sim import make_sim
    from sim.config import load_group_config

    physics_hz = args.physics_hz or int(load_group_config("sim", "default").physics_hz)
    sim = make_sim(world=args.world, physics_hz=physics_hz, control_dt=1.0 / physics_hz)
    try:
        bridge = JsonBridge(
            sim,
            world_seed=args.seed,
            episode_seed=args.episode_seed,
            start=tuple(args.start) if args.start else None,
            host=args.host,
            port=args.port,
            camera_port=None if args.camera_port < 0 else args.camera_port,
            camera_hz=args.camera_hz,
            steering=args.steering,
            throttle=args.throttle,
        )
    except OSError as err:  # a port in use: another bridge is running
        sim.close()
        print(
            f"python -m sim.ardupilot_json: error: cannot listen on udp {args.port} / http {args.camera_port} "
            f"({err.strerror}): stop the other bridge or pass --port / --camera-port",
            file=sys.stderr,
        )
        sys.exit(2)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: bridge.stop())
    camera = bridge.camera.url if bridge.camera else "off"
    world = bridge.world_info()
    origin = world["origin"]
    print(
        f"SITL JSON bridge ready: udp {args.host}:{bridge.port}, camera {camera}, physics {physics_hz} Hz",
        flush=True,
    )
    print(
        f"world {args.world} seed {args.seed}: car at ({world['start']['x']:.1f}, {world['start']['y']:.1f}) m, "
        f"goal at ({world['goal']['x']:.1f}, {world['goal']['y']:.1f}) m"
        + (f", served at {camera.rsplit('/', 1)[0]}/world.json" if bridge.camera else "")
        + f"; start SITL with --home {origin['lat']},{origin['lon']},{origin['alt']:g},0",
        flush=True,
    )
    bridge.start()
    last_frames, last_time = 0, time.perf_counter()
    try:
        while bridge.wait(args.stats_s):
            now, frames = time.perf_counter(), bridge.stats.frames
            if frames > last_frames:
                log.info(
                    "%.0f frames/s, sim time %.1f s, %d camera frames, %d dropped, %d restarts",
                    (frames - last_frames) / (now - last_time),
                    bridge.sim.time,
                    bridge.stats.camera_frames,
                    bridge.stats.dropped,
                    bridge.stats.restarts,
                )
            last_frames, last_time = frames, now
    finally:
        bridge.close()
        print("SITL JSON bridge stopped", flush=True)


if __name__ == "__main__":
    main()
