"""Linux /proc readers shared by the server tests (test_servers.py, test_viewer.py)."""

import os
from pathlib import Path


def listening_sockets(pid: int) -> set[tuple[str, int]]:
    """(hex local address, port) of the TCP sockets process `pid` listens on (/proc)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] == "0A" and fields[9] in inodes:  # 0A = LISTEN
                address, port = fields[1].split(":")
                found.add((address, int(port, 16)))
    return found
