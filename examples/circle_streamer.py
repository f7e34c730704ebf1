"""Example operator-protocol streamer: moves a virtual controller around a circle at 50 Hz.

Standard library only, to show what a real device streamer (e.g. an OpenVR script) needs:
replace `controller_pose()` with the device's pose and buttons. Protocol:
docs/operator-protocol.md. Run a bridge, then:

    python examples/circle_streamer.py --port 7450 --radius 0.05 --duration 10
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import socket
import threading
import time

log = logging.getLogger("circle_streamer")


def controller_pose(t: float, radius: float, period: float) -> tuple[list[float], list[float]]:
    """Position [m] on a horizontal circle (Y-up tracking space) and a fixed orientation."""
    a = 2 * math.pi * t / period
    pos = [radius * (math.cos(a) - 1.0), 1.1, -0.3 + radius * math.sin(a)]
    return pos, [0.0, 0.0, 0.0, 1.0]  # quaternion (x, y, z, w)


def read_bridge(sock: socket.socket) -> None:
    """Log every line the bridge sends (hello, haptic, reject notices)."""
    for line in sock.makefile("r", encoding="utf-8"):
        msg = json.loads(line)
        if msg["type"] == "haptic":
            log.info("vibrate %.2f for %.2f s: %s", msg["strength"], msg["duration"], msg["reason"])
        else:
            log.info("bridge: %s", msg)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=7450)
    ap.add_argument("--radius", type=float, default=0.05, help="[m]")
    ap.add_argument("--period", type=float, default=4.0, help="[s] per revolution")
    ap.add_argument("--duration", type=float, default=10.0, help="[s]")
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")

    sock = socket.create_connection((args.host, args.port))
    threading.Thread(target=read_bridge, args=(sock,), daemon=True).start()
    t0 = time.monotonic()
    seq = 0
    while (t := seq / 50.0) < args.duration:  # 50 Hz schedule; "t" is the device clock
        pos, quat = controller_pose(t, args.radius, args.period)
        stamp = time.monotonic()
        frame = {"type": "frame", "version": 1, "seq": seq, "t": stamp, "pos": pos, "quat": quat,
                 "buttons": {"enable": True, "clutch": False, "identify": False,
                             "constrain": False}}
        sock.sendall((json.dumps(frame) + "\n").encode())
        seq += 1
        time.sleep(max(0.0, t0 + seq / 50.0 - time.monotonic()))
    sock.shutdown(socket.SHUT_RDWR)
    sock.close()
    log.info("sent %d frames", seq)


if __name__ == "__main__":
    main()
