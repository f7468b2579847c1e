"""MJPEG over HTTP (multipart/x-mixed-replace) on localhost: the sim camera as a stream that
OpenCV's VideoCapture opens like an IP camera, so the SITL path and the real car share one reader.
Next to it, small JSON documents (the bridge's `/world.json`), and at `/` an index naming every endpoint.
"""

from __future__ import annotations

import json
import logging
import threading
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import cv2
import numpy as np

log = logging.getLogger(__name__)

BOUNDARY = "frame"


class MjpegServer:
    """Serves the newest published frame to every client of http://host:port/stream.mjpg."""

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 8090,
        path: str = "/stream.mjpg",
        jpeg_quality: int = 85,
        client_timeout_s: float = 5.0,
    ):
        self.path, self.jpeg_quality = path, jpeg_quality
        self.documents: dict[str, tuple[str, Callable[[], dict]]] = {}
        self._frame: bytes | None = None
        self._seq = 0
        self._cond = threading.Condition()
        self._stopping = False
        self._httpd = ThreadingHTTPServer((host, port), _handler_class(self, client_timeout_s))
        self._httpd.daemon_threads = True
        self._thread = threading.Thread(
            target=self._httpd.serve_forever, kwargs={"poll_interval": 0.1}, name="mjpeg-server", daemon=True
        )
        self._thread.start()

    @property
    def port(self) -> int:
        """The bound TCP port (useful when constructed with port 0)."""
        return self._httpd.server_address[1]

    @property
    def url(self) -> str:
        """The stream URL to hand to cv2.VideoCapture."""
        return f"http://{self._httpd.server_address[0]}:{self.port}{self.path}"

    def add_document(self, path: str, description: str, produce: Callable[[], dict]) -> None:
        """Serve `produce()` as JSON at `path` (called per request, from the server's threads)."""
        self.documents[path] = (description, produce)

    def index(self) -> dict:
        """What `/` answers: every endpoint and what it serves."""
        endpoints = {
            self.path: "the onboard camera, MJPEG (multipart/x-mixed-replace); open with cv2.VideoCapture"
        }
        endpoints.update({path: description for path, (description, _) in self.documents.items()})
        return {"endpoints": endpoints}

    @property
    def frames_published(self) -> int:
        """How many frames have been published so far."""
        return self._seq

    def publish(self, rgb: np.ndarray) -> None:
        """JPEG-encode an RGB uint8 image and make it the frame every client gets next."""
        ok, jpeg = cv2.imencode(
            ".jpg", np.ascontiguousarray(rgb[:, :, ::-1]), [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality]
        )
        if not ok:
            raise RuntimeError("JPEG encoding failed")
        with self._cond:
            self._frame, self._seq = jpeg.tobytes(), self._seq + 1
            self._cond.notify_all()

    def next_frame(self, after: int, timeout_s: float) -> tuple[int, bytes | None]:
        """Wait for a frame newer than sequence `after` (or stop, or timeout): (seq, jpeg or None)."""
        with self._cond:
            self._cond.wait_for(lambda: self._stopping or self._seq > after, timeout=timeout_s)
            if self._stopping or self._seq <= after:
                return after, None
            return self._seq, self._frame

    @property
    def stopping(self) -> bool:
        """True once close() has begun; client loops end on it."""
        return self._stopping

    def close(self) -> None:
        """Stop serving, end every client stream and join the server thread."""
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join(timeout=5.0)


def _handler_class(server: MjpegServer, client_timeout_s: float) -> type[BaseHTTPRequestHandler]:
    class Handler(BaseHTTPRequestHandler):
        timeout = client_timeout_s  # socket timeout: a stalled client cannot block a send forever

        def do_GET(self) -> None:  # noqa: N802 (http.server API)
            path = self.path.split("?")[0]
            if path == "/":
                self._json(server.index())
            elif path in server.documents:
                self._json(server.documents[path][1]())
            elif path == server.path:
                self._stream()
            else:
                self.send_error(404, f"no {path} here; endpoints: {', '.join(server.index()['endpoints'])}")

        def _json(self, doc: dict) -> None:
            body = (json.dumps(doc, indent=1) + "\n").encode("utf-8")
            self.send_response(200)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-cache, no-store")
            self.end_headers()
            self.wfile.write(body)

        def _stream(self) -> None:
            self.send_response(200)
            self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
            self.send_header("Cache-Control", "no-cache, no-store")
            self.send_header("Connection", "close")
            self.end_headers()
            seq = 0
            try:
                while not server.stopping:
                    seq, jpeg = server.next_frame(seq, timeout_s=0.25)
                    if jpeg is None:
                        continue
                    self.wfile.write(
                        f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\n"
                        f"Content-Length: {len(jpeg)}\r\n\r\n".encode("ascii")
                        + jpeg
                        + b"\r\n"
                    )
                    self.wfile.flush()
            except (BrokenPipeError, ConnectionResetError, TimeoutError):
                log.debug("MJPEG client %s went away", self.client_address)

        def log_message(self, fmt: str, *args) -> None:
            log.debug("MJPEG %s: " + fmt, self.client_address, *args)

    return Handler
