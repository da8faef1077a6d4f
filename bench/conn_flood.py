#!/usr/bin/env python3
"""Idle and half-sent connections from anyone, against a release `slamboard serve` on
127.0.0.1 with its default connection limits (SECURITY.md, "Anonymous floods"). Bounded: N
idle keep-alive connections and N that never finish their request head, then at most 75 s more.

usage: python3 bench/conn_flood.py [N]      (default 3000; builds nothing: run
       `cargo build --release` first)

Connections come from many loopback addresses (127.1.x.y). Prints how many of them the
server kept open, its open descriptors and RSS, the slowest /healthz while they were held,
and when the half-sent ones (header timeout, 10 s) and the idle ones (idle timeout, 60 s)
were closed.
"""
import os, socket, sys, tempfile, threading, time, urllib.request

sys.path.insert(0, os.path.dirname(__file__))
from benchlib import rss_mb, start_server  # noqa: E402

n = int(sys.argv[1]) if len(sys.argv) > 1 else 3000
binary = os.path.join(os.path.dirname(__file__), "..", "target", "release", "slamboard")



def fds(pid):
    return len(os.listdir(f"/proc/{pid}/fd"))


def connect(port, i, first):
    s = socket.socket()
    s.bind((f"127.1.{1 + i // 250}.{2 + i % 250}", 0))
    s.connect(("127.0.0.1", port))
    s.sendall(first)
    return s


def closed(s):
    s.setblocking(False)
    try:
        return s.recv(65536) == b"" or closed(s)
    except BlockingIOError:
        return False
    except OSError:
        return True


def health(base):
    t = time.monotonic()
    try:
        urllib.request.urlopen(f"{base}/healthz", timeout=10).read()
        return time.monotonic() - t
    except OSError:
        return float("inf")


with tempfile.TemporaryDirectory() as data:
    server, base = start_server(binary, data)
    port = int(base.rsplit(":", 1)[1])
    try:
        start_rss, start_fds = rss_mb(server.pid), fds(server.pid)
        slowest = [0.0]
        done = threading.Event()

        def watch():
            while not done.is_set():
                slowest[0] = max(slowest[0], health(base))
                time.sleep(0.1)

        watcher = threading.Thread(target=watch)
        watcher.start()
        t0 = time.monotonic()
        half = [connect(port, i, b"GET /healthz HTTP/1.1\r\nHost: x") for i in range(n)]
        idle = [connect(port, n + i, b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n") for i in range(n)]
        opened_s = time.monotonic() - t0
        time.sleep(1)
        peak_fds, peak_rss = fds(server.pid), rss_mb(server.pid)
        open_idle = sum(not closed(s) for s in idle)
        open_half = sum(not closed(s) for s in half)
        half_gone = idle_gone = None
        while time.monotonic() - t0 < 75 + opened_s and (idle_gone is None or half_gone is None):
            time.sleep(0.5)
            peak_fds, peak_rss = max(peak_fds, fds(server.pid)), max(peak_rss, rss_mb(server.pid))
            now = time.monotonic() - t0 - opened_s
            if half_gone is None and all(closed(s) for s in half):
                half_gone = now
            if idle_gone is None and all(closed(s) for s in idle):
                idle_gone = now
        done.set()
        watcher.join()
        print(f"{2 * n} connections opened in {opened_s:.1f} s ({n} half-sent, then {n} idle); "
              f"1 s later the server held {open_idle} idle and {open_half} half-sent (cap 1000)")
        print(f"server: {start_fds} -> peak {peak_fds} open descriptors, RSS {start_rss:.0f} -> peak {peak_rss:.0f} MB")
        print(f"slowest /healthz while they were held: {slowest[0] * 1000:.0f} ms")
        print(f"all half-sent closed {half_gone:.1f} s and all idle closed {idle_gone:.1f} s after the last connect"
              if half_gone and idle_gone else f"still open after 75 s: half-sent {half_gone}, idle {idle_gone}")
        for s in idle + half:
            s.close()
    finally:
        server.terminate()
        server.wait()
