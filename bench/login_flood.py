#!/usr/bin/env python3
"""A flood of failed logins with made-up usernames, against a release `slamboard serve` on
127.0.0.1 (SECURITY.md, "Anonymous floods"). Bounded: N requests, all at once, then 10 s.

usage: python3 bench/login_flood.py [N]      (default 1000; builds nothing: run
       `cargo build --release` first)

Each login comes from its own loopback address, as from a thousand machines. Prints the
server's peak RSS during the flood, its RSS 10 s after the last answer, the
slowest /healthz answer while the flood ran, and how the logins were answered (401, 429 or
503). Targets: peak under 300 MB, under 150 MB within 10 s, /healthz within 1 s throughout.
"""
import collections, concurrent.futures, http.client, json, os, sys, tempfile, threading, time, urllib.error, urllib.request

sys.path.insert(0, os.path.dirname(__file__))
from benchlib import rss_mb, start_server  # noqa: E402

n = int(sys.argv[1]) if len(sys.argv) > 1 else 1000
binary = os.path.join(os.path.dirname(__file__), "..", "target", "release", "slamboard")



def login(base, i):
    """One failed login from its own loopback address (127.0.x.y: the whole 127/8 is local),
    so that the per-client limits do not hide the cost of hashing."""
    body = json.dumps({"username": f"nobody{i}", "password": "a-made-up-password"})
    port = int(base.rsplit(":", 1)[1])
    source = (f"127.0.{1 + i // 250}.{2 + i % 250}", 0)
    try:
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=60, source_address=source)
        c.request("POST", "/api/v1/tokens", body, {"Content-Type": "application/json"})
        status = c.getresponse().status
        c.close()
        return status
    except OSError as e:
        return type(e).__name__


with tempfile.TemporaryDirectory() as data:
    server, base = start_server(binary, data)
    try:
        start_rss = rss_mb(server.pid)
        peak = [start_rss]
        slowest_health = [0.0]
        done = threading.Event()

        def watch():
            while not done.is_set():
                peak[0] = max(peak[0], rss_mb(server.pid))
                t = time.monotonic()
                try:
                    urllib.request.urlopen(f"{base}/healthz", timeout=10).read()
                except OSError:
                    pass
                slowest_health[0] = max(slowest_health[0], time.monotonic() - t)
                time.sleep(0.1)

        watcher = threading.Thread(target=watch)
        watcher.start()
        started = time.monotonic()
        with concurrent.futures.ThreadPoolExecutor(max_workers=n) as pool:
            answers = collections.Counter(pool.map(lambda i: login(base, i), range(n)))
        flood_s = time.monotonic() - started
        done.set()
        watcher.join()
        time.sleep(10)
        after = rss_mb(server.pid)
        print(f"{n} concurrent failed logins answered in {flood_s:.1f} s: {dict(answers)}")
        print(f"RSS: {start_rss:.0f} MB at start, {peak[0]:.0f} MB peak (target < 300), "
              f"{after:.0f} MB 10 s after (target < 150)")
        print(f"slowest /healthz during the flood: {slowest_health[0] * 1000:.0f} ms (target < 1000)")
    finally:
        server.terminate()
        server.wait()
