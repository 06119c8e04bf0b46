"""The meshcat server is reachable on 127.0.0.1 only, and its process ends with the command.

Reachability is tested by connecting, not by reading the bind address: for both of the server's
ports (ZMQ commands and the HTTP/websocket page) a TCP connection to 127.0.0.1:PORT must be
accepted, and one to the same port on every other local address of the machine (its eth0
address, say) must be refused. A control makes the refusal meaningful: a plain socket bound to
0.0.0.0 (or ::) on this machine accepts connections on those same addresses, so the refusal
comes from the server's bind, not from a firewall or a dead interface. Addresses that fail the
control are not used; when none is left the tests skip and say so.
"""

from __future__ import annotations

import contextlib
import ipaddress
import itertools
import os
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from gaitbounce.commands.viewing import DEFAULT_VIEW_SOIL
from gaitbounce.model.gait import Gait
from gaitbounce.model.robot import Robot
from gaitbounce.model.soils import get_soil
from gaitbounce.viewer.motion import gait_motion
from gaitbounce.viewer.overlay import OVERLAY_COMMAND, OVERLAY_ID, overlay_text
from gaitbounce.viewer.server import serve_loopback
from tests.procfs import listening_sockets

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="reads /proc to find addresses and processes"
)


def _candidate_addresses() -> list[tuple[int, str]]:
    """Local non-loopback addresses as (family, address): the kernel's own tables."""
    found: set[tuple[int, str]] = set()
    trie = Path("/proc/net/fib_trie")
    if trie.exists():  # IPv4: "|-- A.B.C.D" followed by "/32 host LOCAL"
        lines = trie.read_text().splitlines()
        for prev, line in itertools.pairwise(lines):
            match = re.search(r"\|-- (\d+\.\d+\.\d+\.\d+)$", prev)
            if match and "/32 host LOCAL" in line:
                found.add((socket.AF_INET, match.group(1)))
    inet6 = Path("/proc/net/if_inet6")
    if inet6.exists() and socket.has_ipv6:  # IPv6: hex address, ..., scope (0 = global)
        for line in inet6.read_text().splitlines():
            fields = line.split()
            if fields[3] == "00":
                found.add((socket.AF_INET6, str(ipaddress.IPv6Address(bytes.fromhex(fields[0])))))
    try:  # the address a route out of the machine would use (no packet is sent)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.connect(("192.0.2.1", 9))
            found.add((socket.AF_INET, probe.getsockname()[0]))
    except OSError:
        pass
    return sorted(
        (family, addr) for family, addr in found if not ipaddress.ip_address(addr).is_loopback
    )


def _connects(family: int, address: str, port: int) -> bool:
    """True when a TCP connection to address:port is accepted (refused or unreachable: False)."""
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        sock.settimeout(2.0)
        try:
            sock.connect((address, port))
        except OSError:
            return False
        return True


@pytest.fixture(scope="module")
def other_addresses() -> list[tuple[int, str]]:
    """Non-loopback local addresses on which a wildcard-bound socket is reachable."""
    usable, tried = [], _candidate_addresses()
    for family, address in tried:
        with socket.socket(family, socket.SOCK_STREAM) as listener:
            if family == socket.AF_INET6:
                listener.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_V6ONLY, 1)
            listener.bind(("0.0.0.0" if family == socket.AF_INET else "::", 0))
            listener.listen(1)
            if _connects(family, address, listener.getsockname()[1]):
                usable.append((family, address))
    if not any(family == socket.AF_INET for family, _ in usable):
        pytest.skip(
            "no non-loopback local IPv4 address that accepts local connections (candidates "
            f"from /proc/net/fib_trie and the default route: {tried or 'none'}); the "
            "loopback-only check needs one, e.g. an eth0 address"
        )
    return usable


def _descendants(pid: int) -> set[int]:
    """Process ids of every descendant of `pid` (/proc/*/stat parent links)."""
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            parents[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    found, frontier = set(), {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


def _state(stat_path: Path) -> str:
    return stat_path.read_text().rsplit(")", 1)[1].split()[0]


def _gone(pid: int) -> bool:
    """True when the process has exited: no /proc entry, or every one of its threads a zombie.

    A thread-group leader can show "Z" while its other threads still run and hold its sockets,
    so the leader's state alone is not enough.
    """
    try:
        if _state(Path(f"/proc/{pid}/stat")) != "Z":
            return False
        return all(_state(task / "stat") == "Z" for task in Path(f"/proc/{pid}/task").iterdir())
    except (FileNotFoundError, ProcessLookupError):
        return True


def _wait_gone(pids, timeout_s: float = 10.0) -> set[int]:
    """The processes of `pids` still alive after up to `timeout_s` seconds."""
    deadline = time.monotonic() + timeout_s
    while True:
        left = {pid for pid in pids if not _gone(pid)}
        if not left or time.monotonic() >= deadline:
            return left
        time.sleep(0.05)


def _check_loopback_only(ports, others) -> None:
    for port in ports:
        assert _connects(socket.AF_INET, "127.0.0.1", port), f"127.0.0.1:{port} refused"
        for family, address in others:
            assert not _connects(family, address, port), f"reachable on {address}:{port}"


def test_serve_loopback_accepts_127_0_0_1_only_and_ends_on_close(other_addresses):
    with serve_loopback() as server:
        zmq_port = int(re.fullmatch(r"tcp://127\.0\.0\.1:(\d+)", server.zmq_url).group(1))
        web = re.fullmatch(r"http://127\.0\.0\.1:(\d+)/static/", server.web_url)
        web_port = int(web.group(1))
        pid = server.pid
        assert {port for _, port in listening_sockets(pid)} == {zmq_port, web_port}
        _check_loopback_only((zmq_port, web_port), other_addresses)
        with urllib.request.urlopen(server.web_url, timeout=10) as page:  # it is meshcat
            assert page.status == 200 and b"meshcat" in page.read().lower()
    assert server.process.returncode is not None and _gone(pid)
    assert not _connects(socket.AF_INET, "127.0.0.1", web_port)
    assert not _connects(socket.AF_INET, "127.0.0.1", zmq_port)


def _start_view(*extra: str) -> tuple[subprocess.Popen, int]:
    """`gaitbounce view swimming` in a child process; returns it and its server's pid."""
    proc, server_pid, _ = _start_view_on_port(*extra)
    return proc, server_pid


def _start_view_on_port(*extra: str) -> tuple[subprocess.Popen, int, int]:
    """`gaitbounce view swimming` in a child process: it, its server's pid and web port."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "gaitbounce", "view", "swimming", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        match = re.search(
            r"meshcat viewer: http://127\.0\.0\.1:(\d+)/static/ +\(server pid (\d+)", line
        )
        if match:
            return proc, int(match.group(2)), int(match.group(1))
        if not line and proc.poll() is not None:
            raise AssertionError(f"view ended early: {proc.stderr.read()}")
    proc.kill()
    raise AssertionError("view did not report its server")


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.communicate(timeout=30)


@pytest.mark.parametrize("how", ["SIGINT", "SIGKILL"])
def test_view_server_is_loopback_only_and_ends_with_the_command(other_addresses, how):
    """SIGINT is a Ctrl-C; SIGKILL leaves the command no chance to clean up (regression: the
    server, in its own session, used to outlive a killed command and hold its ports)."""
    proc, server_pid = _start_view()
    try:
        children = _descendants(proc.pid)
        assert server_pid in children
        listening = listening_sockets(server_pid)
        assert {address for address, _ in listening} == {"0100007F"} and len(listening) == 2
        ports = sorted(port for _, port in listening)
        _check_loopback_only(ports, other_addresses)
        proc.send_signal(getattr(signal, how))
        code = proc.wait(timeout=30)
        assert code == (0 if how == "SIGINT" else -signal.SIGKILL)
        assert _wait_gone(children) == set(), "processes outlived the command"
        for port in ports:
            assert not _connects(socket.AF_INET, "127.0.0.1", port)
    finally:
        _stop(proc)
        for pid in _wait_gone([server_pid], 0.0):  # a failed check: do not leave it running
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGTERM)


def _browser_payloads(port: int) -> list[bytes]:
    """Connect to the viewer page's websocket as a browser does; the messages until the server
    closes it (the scene on connect, then a transform per node and frame, and the overlay)."""
    import asyncio

    from tornado.websocket import websocket_connect

    async def listen() -> list[bytes]:
        socket = await websocket_connect(f"ws://127.0.0.1:{port}/")
        payloads = []
        while (message := await socket.read_message()) is not None:
            payloads.append(message)
        return payloads

    return asyncio.run(asyncio.wait_for(listen(), 60))


def _browser_messages(port: int) -> int:
    return len(_browser_payloads(port))


def test_view_once_plays_only_when_a_browser_has_connected():
    """Regression: `view --once` played its cycle to nobody and exited before a browser could
    open the printed URL."""
    proc, server_pid, port = _start_view_on_port("--once", "--speed", "20", "--wait", "30")
    try:
        assert proc.stdout.readline().startswith("waiting up to 30 s for a browser to open http")
        time.sleep(2.0)  # a cycle at --speed 20 lasts 0.17 s: without waiting, it is over
        assert proc.poll() is None, "view --once did not wait for the browser"
        messages = _browser_messages(port)
        assert proc.wait(timeout=60) == 0
        soil = get_soil(DEFAULT_VIEW_SOIL)
        frames = len(gait_motion(Robot.default(), Gait.preset("swimming"), soil).time_s)
        assert proc.stdout.read().splitlines() == ["browser connected", f"played {frames} frames"]
        assert messages > frames  # every frame reached the browser, after the scene itself
        assert _wait_gone([server_pid], 5.0) == set()
    finally:
        _stop(proc)


def test_view_once_without_a_browser_ends_with_one_error_line_after_the_wait():
    proc, server_pid, _ = _start_view_on_port("--once", "--wait", "0.5")
    try:
        assert proc.wait(timeout=60) == 1
        out, err = proc.communicate(timeout=30)
        assert "played" not in out
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: no browser opened http://127.0.0.1:")
        assert lines[0].endswith(" within 0.5 s; open it sooner, wait longer with --wait "
                                 "SECONDS, or play without waiting with --wait 0")  # fmt: skip
        assert _wait_gone([server_pid], 5.0) == set()
    finally:
        _stop(proc)


def test_view_once_leaves_no_process_behind():
    proc, server_pid = _start_view("--once", "--speed", "20", "--wait", "0")
    try:
        children = _descendants(proc.pid)
        assert server_pid in children
        assert proc.wait(timeout=60) == 0
        # one frame per sample of the closed swimming cycle (its end is its start: not repeated)
        soil = get_soil(DEFAULT_VIEW_SOIL)
        frames = len(gait_motion(Robot.default(), Gait.preset("swimming"), soil).time_s)
        assert f"played {frames} frames" in proc.stdout.read()
        assert _wait_gone(children, 5.0) == set()
    finally:
        _stop(proc)


def test_live_view_sends_the_overlay_of_every_frame_and_serves_the_page_that_draws_it():
    """The live view labels what it shows: each frame's overlay (gait, soil, t, B; both gaits
    with --compare) reaches the browser, after the last one sent before it connected."""
    import umsgpack

    argv = ("--compare", "probe", "--once", "--speed", "20", "--wait", "30")
    proc, server_pid, port = _start_view_on_port(*argv)
    try:
        assert proc.stdout.readline().startswith("waiting up to 30 s")
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/static/", timeout=10) as page:
            html = page.read().decode()
        assert f'<pre id="{OVERLAY_ID}"' in html and OVERLAY_COMMAND in html
        assert html.index(OVERLAY_COMMAND) < html.index("viewer.connect()")  # wrapped first
        payloads = _browser_payloads(port)
        assert proc.wait(timeout=60) == 0
    finally:
        _stop(proc)
    commands = [umsgpack.unpackb(p) for p in payloads]
    texts = [c["text"] for c in commands if c.get("type") == OVERLAY_COMMAND]
    soil = get_soil(DEFAULT_VIEW_SOIL)
    robot = Robot.default()
    motions = [
        gait_motion(robot, Gait.preset(name), soil, offset_m=(0.35 * i, 0.0, 0.0))
        for i, name in enumerate(("swimming", "probe"))
    ]
    rate = max(m.sample_rate_hz for m in motions)
    frames = round(max(m.duration_s for m in motions) * rate) + 1
    assert frames > 150  # a whole cycle of swimming: 3.39 s at about 50 Hz
    expected = [overlay_text(motions, 0.0)] + [
        overlay_text(motions, k / rate) for k in range(frames)
    ]
    assert texts == expected
    assert texts[1] == (
        "swimming on North Gower clayey loam 46%: t = 0.00 s, B = +0.00 deg\n"
        "probe on North Gower clayey loam 46%: t = 0.00 s, B = +0.00 deg"
    )
    assert _wait_gone([server_pid], 5.0) == set()
