"""Run a command while counting what reaches UDP 14550 (QGroundControl's port, which the acceptance suite owns).

    python tests/e2e/udp14550_guard.py -- python -m pytest -n 2 tests/e2e/test_fleet.py ...

Binds ``127.0.0.1:14550`` and ``127.0.1.1:14550`` (loopback only), runs the command, then prints the number of
datagrams received and who sent them (a vehicle's GCS link sends from 18570+N, so the source port names the
instance), and exits with the command's status.  Nothing in the test suite may send there: the count must be 0.

If 14550 is already bound by someone else (e.g. the acceptance suite is running), the guard says so and exits 3
without running anything: it never competes for the port, and it is not a test (pytest does not collect it).
"""
from __future__ import annotations

import select
import socket
import subprocess
import sys
import threading

PORT = 14550
HOSTS = ("127.0.0.1", "127.0.1.1")


def main(argv: list[str]) -> int:
    """Bind the guard sockets, run ``argv`` (after ``--``), report the datagrams; returns the exit status."""
    cmd = argv[argv.index("--") + 1:] if "--" in argv else argv
    if not cmd:
        print(__doc__, file=sys.stderr)
        return 2
    socks = []
    for host in HOSTS:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind((host, PORT))
        except OSError as e:
            print(f"udp14550_guard: {host}:{PORT} is taken ({e}): guard skipped, nothing run", file=sys.stderr)
            for x in socks + [s]:
                x.close()
            return 3
        socks.append(s)
    seen: list[tuple[str, tuple, int]] = []
    stop = threading.Event()

    def listen() -> None:
        while not stop.is_set():
            ready, _, _ = select.select(socks, [], [], 0.2)
            for s in ready:
                data, src = s.recvfrom(65535)
                seen.append((s.getsockname()[0], src, len(data)))

    t = threading.Thread(target=listen, daemon=True)
    t.start()
    try:
        rc = subprocess.call(cmd)
    finally:
        stop.set()
        t.join()
        for s in socks:                 # what is still queued
            s.setblocking(False)
            while True:
                try:
                    data, src = s.recvfrom(65535)
                except BlockingIOError:
                    break
                seen.append((s.getsockname()[0], src, len(data)))
            s.close()
    senders: dict = {}
    for host, src, _ in seen:
        senders[(host, src)] = senders.get((host, src), 0) + 1
    print(f"udp14550_guard: {len(seen)} datagrams reached UDP {PORT} on {', '.join(HOSTS)}")
    for (host, src), k in sorted(senders.items(), key=lambda kv: -kv[1]):
        print(f"udp14550_guard:   {k} to {host} from {src[0]}:{src[1]}")
    return rc


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
