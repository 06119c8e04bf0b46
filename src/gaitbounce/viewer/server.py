"""The viewer's live server: meshcat's ZMQ/websocket bridge bound to 127.0.0.1 only.

`serve_loopback()` starts the bridge in a child process bound to 127.0.0.1 (the stock
`meshcat-server` listens on every interface), and `GaitScene.play` drives it in real time from
Python; `ViewerServer.wait_for_client` waits (with a timeout) until a browser has the page open,
so that a single played cycle is seen; `ViewerServer.close` (also on Ctrl-C) terminates the
child, and the child ends by itself when the parent dies. The bridge serves meshcat's page with
the text overlay (`gaitbounce.viewer.overlay`), forwards the overlay messages to the browsers and
replays the last one to a browser that connects later.
"""

from __future__ import annotations

import os
import selectors
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gaitbounce.errors import ViewerError
from gaitbounce.viewer.overlay import OVERLAY_COMMAND, overlay_page

if TYPE_CHECKING:
    import meshcat
    from tornado.httpserver import HTTPServer

__all__ = ["ViewerServer", "serve_loopback"]

_SERVER_START_TIMEOUT_S = 20.0

_SERVER_CODE = "from gaitbounce.viewer.server import serve_forever; serve_forever()"

CLIENTS_COMMAND = b"clients"
"""ZMQ request our bridge answers with the number of connected browsers (stock meshcat has
only "wait", which blocks without a timeout)."""

_CLIENT_POLL_S = 0.1


def _exit_with_parent() -> None:
    """Block until stdin, a pipe from the parent, reaches end-of-file; then end this process.

    The parent holds the pipe's other end and never writes to it: end-of-file comes when the
    parent closes it (`ViewerServer.close`) or dies in any way, even by SIGKILL, which no signal
    handler of the parent can catch.
    """
    try:
        while os.read(0, 4096):
            pass
    finally:
        os._exit(0)


def serve_forever() -> None:
    """Child process: meshcat's ZMQ/websocket bridge with both sockets on 127.0.0.1 only."""
    import stat
    import threading

    import tornado.web
    from meshcat.servers import zmqserver

    index = Path(zmqserver.VIEWER_ROOT) / zmqserver.VIEWER_HTML
    page = overlay_page(index.read_text(encoding="utf-8"))

    if stat.S_ISFIFO(os.fstat(0).st_mode):  # started by serve_loopback: live as long as it
        threading.Thread(target=_exit_with_parent, daemon=True).start()

    class LoopbackApplication(tornado.web.Application):
        def listen(self, port: int, address: str | None = "", **kwargs: Any) -> HTTPServer:
            return super().listen(port, address="127.0.0.1", **kwargs)

    class PageHandler(tornado.web.RequestHandler):
        """meshcat's viewer page with gaitbounce's overlay box (`overlay_page`)."""

        def get(self) -> None:
            self.set_header("Cache-Control", "no-store")
            self.set_header("Content-Type", "text/html; charset=utf-8")
            self.write(page)

    class LoopbackBridge(zmqserver.ZMQWebSocketBridge):
        overlay: bytes | None = None  # the last overlay message, for a browser that comes later

        def handle_zmq(self, frames: list[bytes]) -> None:
            if frames and frames[0] == CLIENTS_COMMAND:
                self.zmq_socket.send(str(len(self.websocket_pool)).encode("ascii"))
                return
            if frames and frames[0] == OVERLAY_COMMAND.encode("ascii") and len(frames) == 3:
                self.overlay = frames[2]
                self.forward_to_websockets(frames)
                self.zmq_socket.send(b"ok")
                return
            super().handle_zmq(frames)

        def send_scene(self, websocket: Any) -> None:
            super().send_scene(websocket)
            if self.overlay is not None:
                websocket.write_message(self.overlay, binary=True)

        def make_app(self) -> tornado.web.Application:
            return LoopbackApplication(
                [
                    (r"/static/(?:index\.html)?", PageHandler),
                    (
                        r"/static/(.*)",
                        zmqserver.StaticFileHandlerNoCache,
                        {"path": zmqserver.VIEWER_ROOT, "default_filename": zmqserver.VIEWER_HTML},
                    ),
                    (r"/", zmqserver.WebSocketHandler, {"bridge": self}),
                ]
            )

    bridge = LoopbackBridge(host="127.0.0.1")
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    # nobody reads the pipe from here on: a full pipe must never block the server
    sys.stdout = open(os.devnull, "w")
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


class ViewerServer:
    """A meshcat server in a child process bound to 127.0.0.1; close it with `close()`.

    Use as a context manager. The child runs in its own session, so a Ctrl-C in the terminal
    reaches only the parent, which then terminates it (SIGTERM, then SIGKILL after 3 s). The
    child also ends by itself when its stdin, a pipe from the parent, closes: when the parent
    dies without cleaning up (SIGKILL, a crash), the server does not outlive it.

    Attributes:
        process: the child `subprocess.Popen`.
        zmq_url: the ZMQ address commands go to (tcp://127.0.0.1:PORT).
        web_url: the page to open in a browser (http://127.0.0.1:PORT/static/).

    """

    def __init__(self, process: subprocess.Popen, zmq_url: str, web_url: str) -> None:
        self.process = process
        self.zmq_url = zmq_url
        self.web_url = web_url

    @property
    def pid(self) -> int:
        """Process id of the server."""
        return self.process.pid

    def visualizer(self) -> meshcat.Visualizer:
        """A `meshcat.Visualizer` connected to this server (it prints the URL)."""
        import meshcat

        return meshcat.Visualizer(zmq_url=self.zmq_url)

    def clients(self, timeout_s: float = 5.0) -> int | None:
        """Browsers connected to the page now, or None when the server does not answer in time."""
        import zmq

        socket: zmq.Socket = zmq.Context.instance().socket(zmq.REQ)
        socket.setsockopt(zmq.LINGER, 0)
        try:
            socket.connect(self.zmq_url)
            socket.send(CLIENTS_COMMAND)
            if not socket.poll(max(round(timeout_s * 1000.0), 0)):
                return None
            return int(socket.recv())
        finally:
            socket.close()

    def wait_for_client(self, timeout_s: float) -> bool:
        """Wait until a browser has the viewer page open; False when none has after `timeout_s`.

        The page receives the scene drawn so far when it connects, then every frame sent after.
        """
        deadline = time.monotonic() + timeout_s
        while True:
            count = self.clients(max(deadline - time.monotonic(), _CLIENT_POLL_S))
            if count:
                return True
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            time.sleep(min(_CLIENT_POLL_S, remaining))

    def close(self) -> None:
        """Terminate the server and reap it; safe to call twice."""
        if self.process.stdin is not None:
            self.process.stdin.close()
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        for stream in (self.process.stdout, self.process.stderr):
            if stream is not None:
                stream.close()

    def __enter__(self) -> ViewerServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def serve_loopback(timeout_s: float = _SERVER_START_TIMEOUT_S) -> ViewerServer:
    """Start a meshcat server bound to 127.0.0.1 in a child process.

    Raises:
        ViewerError: the server did not report its URLs within `timeout_s` seconds.

    """
    process = subprocess.Popen(
        [sys.executable, "-u", "-c", _SERVER_CODE],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        stdin=subprocess.PIPE,  # never written: its end-of-file tells the child we are gone
        start_new_session=True,
    )
    server = ViewerServer(process, "", "")
    deadline = time.monotonic() + timeout_s
    urls: dict[str, str] = {}
    try:
        # Read the raw pipe (a buffered readline could hold the second line back from select).
        assert process.stdout is not None  # stdout=subprocess.PIPE above
        fd = process.stdout.fileno()
        pending = b""
        with selectors.DefaultSelector() as selector:
            selector.register(fd, selectors.EVENT_READ)
            while len(urls) < 2:
                remaining = deadline - time.monotonic()
                if remaining <= 0 or not selector.select(remaining):
                    raise ViewerError(f"the meshcat server did not start within {timeout_s:g} s")
                chunk = os.read(fd, 4096)
                if not chunk:
                    process.wait()
                    raise ViewerError(
                        f"the meshcat server exited with code {process.returncode} before "
                        "reporting its URL"
                    )
                pending += chunk
                *lines, pending = pending.split(b"\n")
                for line in lines:
                    key, _, value = line.decode("utf-8", "replace").strip().partition("=")
                    if key in ("zmq_url", "web_url"):
                        urls[key] = value
    except BaseException:
        server.close()
        raise
    server.zmq_url = urls["zmq_url"]
    server.web_url = urls["web_url"]
    return server
