"""A real MJPEG stream served over HTTP on the loopback address, for the live input tests."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

BOUNDARY = "unifiednetframe"


def free_port() -> int:
    """A TCP port free on 127.0.0.1 right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def mjpeg_stream(jpegs: Sequence[bytes], fps: float, seconds: float) -> Iterator[dict]:
    """Serve `multipart/x-mixed-replace` JPEG parts (the frames in turn) at `fps` for
    `seconds` to each client of http://127.0.0.1:PORT/stream, then end the response.
    Yields {"url": ..., "sent": frames sent so far (all clients), "stop": an Event that ends
    the stream at once}."""
    state = {"sent": 0, "stop": threading.Event()}

    class Handler(BaseHTTPRequestHandler):
        def do_GET(self):  # noqa: N802 (http.server's name)
            self.send_response(200)
            self.send_header("Content-Type", f"multipart/x-mixed-replace;boundary={BOUNDARY}")
            self.end_headers()
            start, n = time.monotonic(), 0
            try:
                while time.monotonic() - start < seconds and not state["stop"].is_set():
                    data = jpegs[n % len(jpegs)]
                    self.wfile.write(f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(data)}\r\n\r\n".encode() + data + b"\r\n")
                    self.wfile.flush()
                    n += 1
                    state["sent"] += 1
                    time.sleep(max(0.0, start + n / fps - time.monotonic()))
            except (BrokenPipeError, ConnectionResetError):
                pass

        def log_message(self, *args):
            pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    server.daemon_threads = True
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    state["url"] = f"http://127.0.0.1:{server.server_address[1]}/stream"
    try:
        yield state
    finally:
        state["stop"].set()
        server.shutdown()
        server.server_close()
