#!/usr/bin/env python3
"""How slamboard's costs grow with the challenge: 1k, 10k and 100k submissions, on SQLite and
on PostgreSQL, against a release `slamboard serve` on 127.0.0.1 only.

Each challenge has 20 sequences (10,000 poses of ground truth each, uploaded through the API)
and up to 2,000 teams: 1k = 1,000 teams x 1 submission, 10k = 2,000 x 5, 100k = 2,000 x 50.
The submissions, their scorings and per-sequence results are seeded straight into SQLite
(bench/scaleseed.py: team skill, sequence difficulty, per-run spread, 2 % failed sequences),
not scored by the evaluator; the PostgreSQL challenge is the same database copied with
`slamboard copy-db`. For each engine and size it measures:

- the leaderboard's build, from the server's own `slamboard_leaderboard_build_duration_seconds`: cold
  (after a restart: every scoring is read) and after an organiser hides and shows an entry
  (what a commit costs the next reader; median of 5), with the client's time of that GET;
- the server's RSS after those builds, and the database's size;
- the leaderboard JSON and page as a browser asks for them (Accept-Encoding: gzip, deflate,
  br, zstd), open loop at 2,000 req/s for 10 s (wrk2's method,
  tests/benches/http_load.rs): p50 / p99 / p99.9, beside nginx serving the same bytes;
- the organiser's submissions list (page 1) and a search (`?q=`), median of 5;
- `submissions.zip` of the whole track (time and size);
- a rescore of the whole track: the time until its jobs are queued (the last step: the
  in-process worker is off for it).

Then a deadline rush on the largest size of each engine: the scoring rate alone (8 uploads
of 20 sequences x 10,000 poses one after another, each scored before the next), then uploads
from distinct teams at 1.5x that rate for SLAMBOARD_SCALE_RUSH_S seconds (default 40): upload
latency and failures, the queue's length over time, and the time to drain, whose rate is
compared with the rate alone.

It prints one table and writes docs/src/benchmarks/scale.svg (cost against size, log-log).

usage: bench/scale.py [sizes, default 1k,10k,100k] > scale.log
       bench/scale.py --plot scale.log [more.log]   (the table and figure from runs' logs)   (from the repository root; needs wrk for
       nothing, nginx-light for the control, postgresql-15 and root for the PostgreSQL runs;
       SLAMBOARD_SCALE_ENGINES=sqlite skips PostgreSQL)
Bounded: every phase has a fixed count or duration, the servers and PostgreSQL are stopped.
"""
import contextlib, io, json, math, os, random, re, shutil, statistics, subprocess, sys, tempfile, threading, time
import urllib.error, urllib.request, zipfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from benchlib import PGBIN, Uploads, call, free_port, http_load, multipart, nginx_control, open_loop, postgres, rss_mb, start_server  # noqa: E402
from scaleseed import attach_files, seed  # noqa: E402

root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
binary = os.path.join(root, "target", "release", "slamboard")
SIZES = {"1k": (1000, 1000), "10k": (10_000, 2000), "100k": (100_000, 2000)}
SEQS, GT_POSES = 20, 10_000
RUSH_S = max(10, min(300, int(os.environ.get("SLAMBOARD_SCALE_RUSH_S", "40"))))


def trajectory(seed_, noise, poses=GT_POSES):
    rng = random.Random(seed_)
    out = []
    for i in range(poses):
        s = i * 0.01
        x = 5 * math.sin(0.1 * s + seed_) + rng.gauss(0, noise)
        y = 3 * math.cos(0.1 * s + seed_) + rng.gauss(0, noise)
        out.append(f"{1_700_000_000 + s:.6f} {x:.6f} {y:.6f} 0.1 0 0 {math.sin(s / 20):.9f} {math.cos(s / 20):.9f}\n")
    return "".join(out).encode()


def timed(method, url, token=None, body=None, ctype="application/json"):
    """(seconds, body bytes) of one request."""
    req = urllib.request.Request(url, data=body, method=method)
    if token:
        req.add_header("Authorization", f"Bearer {token}")
    if body is not None:
        req.add_header("Content-Type", ctype)
    t0 = time.perf_counter()
    with urllib.request.urlopen(req, timeout=600) as r:
        data = r.read()
    return time.perf_counter() - t0, data


def evaluations(base):
    """(count, sum of seconds) of the server's evaluation jobs so far."""
    text = urllib.request.urlopen(f"{base}/metrics", timeout=60).read().decode()
    count = re.search(r"^slamboard_evaluation_duration_seconds_count (\S+)", text, re.M)
    total = re.search(r"^slamboard_evaluation_duration_seconds_sum (\S+)", text, re.M)
    return (int(float(count.group(1))), float(total.group(1))) if count else (0, 0.0)


def build_stats(base):
    """(count, sum of seconds) of the server's leaderboard builds so far."""
    text = urllib.request.urlopen(f"{base}/metrics", timeout=60).read().decode()
    count = re.search(r"^slamboard_leaderboard_build_duration_seconds_count (\S+)", text, re.M)
    total = re.search(r"^slamboard_leaderboard_build_duration_seconds_sum (\S+)", text, re.M)
    return (int(float(count.group(1))), float(total.group(1))) if count else (0, 0.0)


def built(base, get):
    """Runs `get` (a request that needs a fresh table) and returns (client seconds, server
    build seconds summed over the builds it caused)."""
    n0, s0 = build_stats(base)
    seconds = get()
    n1, s1 = build_stats(base)
    return seconds, (s1 - s0) if n1 > n0 else float("nan")


def prepare(data_dir, size):
    """A data directory with the track `scale` (20 sequences) and `size`'s seeded challenge:
    (the seeded teams' API tokens, the sequences' slugs). Every seeded submission has the
    files of one real upload (20 files of 10 poses, which fail to score: what is measured is
    the cost per submission and file, not the bytes)."""
    import sqlite3
    subs, teams = SIZES[size]
    subprocess.run([binary, "admin", "create-organiser", "--data-dir", data_dir, "--username", "org", "--password-stdin"], input=b"scale-organiser-pw\n", check=True, stdout=subprocess.DEVNULL)
    subprocess.run([binary, "admin", "create-track", "--data-dir", data_dir, "--slug", "scale", "--name", "Scale"], check=True, stdout=subprocess.DEVNULL)
    slugs = [f"{['geo', 'vis', 'mix', 'dark'][i % 4]}-{i:02d}" for i in range(SEQS)]
    server, base = start_server(binary, data_dir)
    try:
        org = login(base)
        for i, slug in enumerate(slugs):
            body, ct = multipart({"slug": slug, "category": slug.split("-")[0]}, [("file", f"{slug}.txt", trajectory(i, 0.0))])
            call("POST", f"{base}/api/v1/tracks/scale/sequences", body, org, ct)
    finally:
        server.terminate()
        server.wait(timeout=60)
    db_path = os.path.join(data_dir, "slamboard.db")
    db = sqlite3.connect(db_path)
    track_id = db.execute("SELECT id FROM tracks WHERE slug = 'scale'").fetchone()[0]
    seq_ids = [r[0] for r in db.execute("SELECT id FROM sequences WHERE track_id = ? ORDER BY id", (track_id,))]
    db.close()
    users = seed(db_path, track_id, seq_ids, subs, teams)
    tokens = tokens_for(db_path, users, 2000)
    server, base = start_server(binary, data_dir)
    try:
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            for k, slug in enumerate(slugs):
                z.writestr(f"{slug}.txt", trajectory(k, 0.01, poses=10))
        body, ct = multipart({"method": "files of every seeded submission"}, [("file", "results.zip", buf.getvalue())])
        model = call("POST", f"{base}/api/v1/tracks/scale/submissions", body, tokens[-1], ct)["id"]
        wait_scored(base, tokens[-1], model)
    finally:
        server.terminate()
        server.wait(timeout=60)
    attach_files(db_path, track_id, model)
    return tokens[:-1], slugs


def login(base):
    return call("POST", f"{base}/api/v1/tokens", json.dumps({"username": "org", "password": "scale-organiser-pw"}).encode())["token"]


def tokens_for(db_path_or_url, users, n):
    """API tokens for the first `n` seeded users (inserted into SQLite before the copy)."""
    import hashlib, sqlite3
    db = sqlite3.connect(db_path_or_url)
    now = int(time.time() * 1000)
    out = []
    with db:
        for i, (_, user) in enumerate(users[:n]):
            secret = f"slb_scale_{i:04d}_" + hashlib.sha256(f"scale{i}".encode()).hexdigest()
            db.execute("INSERT INTO api_tokens (user_id, token_hash, prefix, created_at) VALUES (?, ?, ?, ?)", (user, hashlib.sha256(secret.encode()).hexdigest(), secret[:12], now))
            out.append(secret)
    db.close()
    return out


def percentile(values, q):
    v = sorted(values)
    return v[min(len(v) - 1, int(q * len(v)))] if v else float("nan")


def measure(base, server, db_size, figures):
    """The per-size figures, into `figures` (a dict)."""
    org = login(base)
    json_url = f"{base}/api/v1/tracks/scale/leaderboard"
    page_url = f"{base}/tracks/scale"
    figures["cold_client_s"], figures["cold_build_s"] = built(base, lambda: timed("GET", json_url)[0])
    board = json.loads(timed("GET", json_url)[1])
    figures["entries"] = len(board["rows"])
    figures["cold_page_s"] = timed("GET", page_url)[0]
    # An organiser hides the leader's submission and shows it again: each commit is followed
    # by a reader who waits for the rebuild.
    leader = board["rows"][0]["submission_id"]
    changes = []
    for i in range(10):
        call("PATCH", f"{base}/api/v1/submissions/{leader}", json.dumps({"hidden": i % 2 == 0}).encode(), org)
        changes.append(built(base, lambda: timed("GET", json_url)[0]))
    figures["change_client_s"] = statistics.median(c for c, _ in changes)
    figures["change_build_s"] = statistics.median(b for _, b in changes)
    figures["rss_mb"] = rss_mb(server.pid)
    figures["db_mb"] = db_size() / 1e6
    # Asked as a browser asks (the 2,000-entry JSON is 2.8 MB as it is: 2,000 of them a second
    # are more than this machine's loopback carries, for nginx too), and nginx serves the
    # same bytes, as they were answered.
    browser = "gzip, deflate, br, zstd"

    def answered(url):
        req = urllib.request.Request(url, headers={"Accept-Encoding": browser})
        for _ in range(3):  # the first request that accepts gzip starts the table's gzip
            with urllib.request.urlopen(req, timeout=60) as r:
                body, encoding = r.read(), r.headers.get("Content-Encoding", "identity")
            time.sleep(0.3)
        return body, encoding

    json_bytes, json_encoding = answered(json_url)
    page_bytes, page_encoding = answered(page_url)
    figures["json_kb"], figures["page_kb"] = len(json_bytes) / 1e3, len(page_bytes) / 1e3
    figures["encoding"] = f"{json_encoding}/{page_encoding}"
    lines = {"json": open_loop(json_url, browser), "page": open_loop(page_url, browser)}
    with nginx_control({"leaderboard.json": json_bytes, "page.html": page_bytes}) as nginx_url:
        if nginx_url:
            lines["nginx"] = open_loop(f"{nginx_url}/leaderboard.json")
            lines["nginx_page"] = open_loop(f"{nginx_url}/page.html")
    for name, line in lines.items():
        for q in ("p50", "p99", "p99.9"):
            m = re.search(rf"{re.escape(q)} ([\d.]+) ms", line)
            figures[f"{name}_{q}"] = float(m.group(1)) if m else float("nan")
        figures[f"{name}_line"] = line
    lst = [timed("GET", f"{base}/api/v1/tracks/scale/submissions?page=1", org)[0] for _ in range(5)]
    figures["list_s"] = statistics.median(lst)
    search = [timed("GET", f"{base}/api/v1/tracks/scale/submissions?q=team%2001234", org)[0] for _ in range(5)]
    figures["search_s"] = statistics.median(search)
    figures["zip_s"], data = timed("GET", f"{base}/api/v1/tracks/scale/submissions.zip", org)
    figures["zip_mb"] = len(data) / 1e6


def rescore_time(base):
    org = login(base)
    t, data = timed("POST", f"{base}/api/v1/tracks/scale/rescore", org, b"")
    return t, json.loads(data)["queued"]


def upload_body(i):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for k in range(SEQS):
            z.writestr(f"{SLUGS[k]}.txt", trajectory(k, 0.01 + 0.001 * (i % 7)))
    return multipart({"method": f"rush {i}"}, [("file", "results.zip", buf.getvalue())])


def queue_counts(base, org):
    return call("GET", f"{base}/api/v1/queue", token=org)["counts"]


def wait_scored(base, token, sid, limit=600):
    deadline = time.time() + limit
    while time.time() < deadline:
        if call("GET", f"{base}/api/v1/submissions/{sid}", token=token)["status"] in ("done", "failed"):
            return True
        time.sleep(0.05)
    return False


def rush(base, tokens, figures):
    """The scoring rate alone, then a rush above it; figures into `figures`."""
    org = login(base)
    bodies = [upload_body(i) for i in range(8)]
    # Alone: one at a time, each scored before the next; the rate is what the worker's own
    # evaluations took (the server's evaluation histogram), not the round trips around them.
    n0, s0 = evaluations(base)
    for i in range(8):
        body, ct = bodies[i]
        sid = call("POST", f"{base}/api/v1/tracks/scale/submissions", body, tokens[i], ct)["id"]
        wait_scored(base, tokens[i], sid)
    n1, s1 = evaluations(base)
    alone = (n1 - n0) / (s1 - s0)
    figures["rate_alone"] = alone
    rate = 1.5 * alone
    n = int(rate * RUSH_S)
    users = tokens[8:8 + n]
    uploads = Uploads(f"{base}/api/v1/tracks/scale/submissions")
    latencies, failures, ids = uploads.latencies, uploads.errors, uploads.ids

    samples, stop = [], threading.Event()
    start = time.perf_counter()

    def sample():
        # The queue's length (queued + running) once a second, until it has drained.
        while not stop.is_set():
            c = queue_counts(base, org)
            samples.append((time.perf_counter() - start, c.get("queued", 0) + c.get("running", 0)))
            stop.wait(1.0)

    sampler = threading.Thread(target=sample)
    sampler.start()
    threads = []
    for i, token in enumerate(users):
        delay = start + i / rate - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        th = threading.Thread(target=uploads.upload, args=(token, *bodies[i % len(bodies)]))
        th.start()
        threads.append(th)
    for th in threads:
        th.join()
    rush_end = time.perf_counter()
    c = queue_counts(base, org)
    left = c.get("queued", 0) + c.get("running", 0)
    while time.perf_counter() - rush_end < 900:
        c = queue_counts(base, org)
        if c.get("queued", 0) + c.get("running", 0) == 0:
            break
        time.sleep(0.2)
    stop.set()
    sampler.join()
    drained = time.perf_counter()
    figures.update(
        rush_uploads=len(users), rush_rate=rate, rush_failures=len(failures), rush_errors=failures[:3],
        rush_s=RUSH_S, upload_p50=percentile(latencies, 0.5), upload_p99=percentile(latencies, 0.99),
        queue_max=max(p for _, p in samples), drain_s=drained - rush_end,
        drain_left=left, drain_rate=left / max(1e-9, drained - rush_end), queue=samples,
    )


def run(engine, size, pg):
    figures = {"engine": engine, "size": size}
    with tempfile.TemporaryDirectory(prefix="slamboard-scale.") as data_dir:
        t = time.perf_counter()
        tokens, slugs = prepare(data_dir, size)
        global SLUGS
        SLUGS = slugs
        db_path = os.path.join(data_dir, "slamboard.db")
        figures["seed_s"] = time.perf_counter() - t
        args = ["--in-process-worker", "false"]
        if engine == "postgres":
            url = pg[0](f"scale_{size}")
            subprocess.run([binary, "copy-db", "--from", f"sqlite://{db_path}", "--to", url], check=True, stdout=subprocess.DEVNULL)
            args += ["--database-url", url]
            db_size = lambda: pg[1](f"scale_{size}")  # noqa: E731
        else:
            db_size = lambda: sum(os.path.getsize(os.path.join(data_dir, f)) for f in os.listdir(data_dir) if f.startswith("slamboard.db"))  # noqa: E731
        results_rows = SIZES[size][0] * SEQS
        figures["results_rows"] = results_rows
        server, base = start_server(binary, data_dir, args=args)
        try:
            measure(base, server, db_size, figures)
            figures["rescore_s"], figures["rescore_queued"] = rescore_time(base)
        finally:
            server.terminate()
            server.wait(timeout=120)
        if size == RUSH_SIZE:
            # The rescore's jobs are dropped: the rush starts from an empty queue, with the
            # worker in the server as a one-machine deployment has it.
            clear_queue(engine, db_path, args)
            server, base = start_server(binary, data_dir, args=[a for a in args if a not in ("--in-process-worker", "false")])
            try:
                rush(base, tokens, figures)
                figures["rush_rss_mb"] = rss_mb(server.pid)
            finally:
                server.terminate()
                server.wait(timeout=120)
    return figures


def clear_queue(engine, db_path, args):
    sql = "DELETE FROM jobs WHERE state IN ('queued', 'running')"
    if engine == "sqlite":
        import sqlite3
        db = sqlite3.connect(db_path)
        with db:
            db.execute(sql)
        db.close()
    else:
        url = args[args.index("--database-url") + 1]
        name = url.rsplit("/", 1)[1]
        host_port = url.split("@")[1].split("/")[0]
        port = host_port.split(":")[1]
        subprocess.run(["runuser", "-u", "postgres", "--", f"{PGBIN}/psql", "-X", "-q", "-h", "127.0.0.1", "-p", port, "-U", "postgres", "-d", name, "-c", sql], check=True, stdout=subprocess.DEVNULL)


def svg(rows, path):
    """Build time, RSS and the JSON's p99.9 against the number of submissions, log-log."""
    series = [("build after a change, ms", lambda f: f["change_build_s"] * 1e3), ("cold build, ms", lambda f: f["cold_build_s"] * 1e3),
              ("RSS, MB", lambda f: f["rss_mb"]), ("JSON p99.9, ms", lambda f: f["json_p99.9"]), ("page p99.9, ms", lambda f: f["page_p99.9"])]
    colours = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd"]
    w, h, left, bottom, top, right = 720, 400, 60, 50, 20, 250
    xs = [SIZES[f["size"]][0] for f in rows]
    ys = [v for f in rows for _, g in series for v in [g(f)] if v > 0 and math.isfinite(v)]
    x0, x1 = math.log10(min(xs)) - 0.1, math.log10(max(xs)) + 0.1
    y0, y1 = math.floor(math.log10(min(ys))), math.ceil(math.log10(max(ys)))
    px = lambda x: left + (math.log10(x) - x0) / (x1 - x0) * (w - left - right)  # noqa: E731
    py = lambda y: h - bottom - (math.log10(y) - y0) / (y1 - y0) * (h - bottom - top)  # noqa: E731
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="11">',
           f'<rect width="{w}" height="{h}" fill="white"/>']
    for e in range(y0, y1 + 1):
        y = py(10 ** e)
        out.append(f'<line x1="{left}" x2="{w - right}" y1="{y:.1f}" y2="{y:.1f}" stroke="#ddd"/><text x="{left - 6}" y="{y + 4:.1f}" text-anchor="end">{10 ** e:g}</text>')
    for x in sorted(set(xs)):
        out.append(f'<line x1="{px(x):.1f}" x2="{px(x):.1f}" y1="{top}" y2="{h - bottom}" stroke="#eee"/><text x="{px(x):.1f}" y="{h - bottom + 16}" text-anchor="middle">{x:,}</text>')
    out.append(f'<text x="{(left + w - right) / 2}" y="{h - 10}" text-anchor="middle">submissions (20 sequences each)</text>')
    legend = 0
    for (name, g), colour in zip(series, colours):
        for engine, dash in (("sqlite", ""), ("postgres", ' stroke-dasharray="5,3"')):
            pts = [(SIZES[f["size"]][0], g(f)) for f in rows if f["engine"] == engine and g(f) > 0 and math.isfinite(g(f))]
            if not pts:
                continue
            d = " ".join(f"{px(x):.1f},{py(y):.1f}" for x, y in pts)
            out.append(f'<polyline points="{d}" fill="none" stroke="{colour}" stroke-width="2"{dash}/>')
            out.extend(f'<circle cx="{px(x):.1f}" cy="{py(y):.1f}" r="3" fill="{colour}"/>' for x, y in pts)
            ly = top + 14 * legend
            out.append(f'<line x1="{w - right + 10}" x2="{w - right + 30}" y1="{ly + 8}" y2="{ly + 8}" stroke="{colour}" stroke-width="2"{dash}/><text x="{w - right + 34}" y="{ly + 12}">{name} ({engine})</text>')
            legend += 1
    out.append("</svg>")
    with open(path, "w") as f:
        f.write("\n".join(out) + "\n")


def report(rows):
    """The table, the rush lines and docs/src/benchmarks/scale.svg from `rows`."""
    print()
    print("| engine | submissions | results rows | DB MB | entries | build cold / after a change | GET after a change | RSS MB | JSON p50/p99/p99.9 ms | nginx, same bytes | page p50/p99/p99.9 ms | nginx, same bytes | list / search | zip | rescore queued |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for f in rows:
        print(f"| {f['engine']} | {SIZES[f['size']][0]:,} | {f['results_rows']:,} | {f['db_mb']:.0f} | {f['entries']:,} | {f['cold_build_s'] * 1e3:.0f} / {f['change_build_s'] * 1e3:.1f} ms | {f['change_client_s'] * 1e3:.1f} ms | {f['rss_mb']:.0f} | "
              f"{f['json_p50']:.2f} / {f['json_p99']:.2f} / {f['json_p99.9']:.2f} | {f.get('nginx_p50', float('nan')):.2f} / {f.get('nginx_p99', float('nan')):.2f} / {f.get('nginx_p99.9', float('nan')):.2f} | "
              f"{f['page_p50']:.2f} / {f['page_p99']:.2f} / {f['page_p99.9']:.2f} | {f.get('nginx_page_p50', float('nan')):.2f} / {f.get('nginx_page_p99', float('nan')):.2f} / {f.get('nginx_page_p99.9', float('nan')):.2f} | {f['list_s'] * 1e3:.0f} / {f['search_s'] * 1e3:.0f} ms | {f['zip_s']:.1f} s, {f['zip_mb']:.0f} MB | {f['rescore_queued']:,} in {f['rescore_s']:.2f} s |")
    print()
    for f in rows:
        print(f"{f['engine']} {f['size']}: JSON {f['json_kb']:.0f} KB, page {f['page_kb']:.0f} KB as sent ({f['encoding']}); cold: GET {f['cold_client_s'] * 1e3:.0f} ms, page {f['cold_page_s'] * 1e3:.0f} ms; seeded in {f['seed_s']:.0f} s")
    print()
    for f in rows:
        if "rate_alone" in f:
            samples = f.get("queue", [])
            q = ", ".join(f"{t:.0f}s:{n}" for t, n in samples[:: max(1, len(samples) // 20)]) or "(not in the log)"
            print(f"deadline rush, {f['engine']} {f['size']}: scoring alone {f['rate_alone']:.2f}/s; {f['rush_uploads']} uploads at {f['rush_rate']:.2f}/s for {f.get('rush_s', RUSH_S)} s: "
                  f"{f['rush_failures']} failed, upload p50 {f['upload_p50'] * 1e3:.0f} ms p99 {f['upload_p99'] * 1e3:.0f} ms, queue at most {f['queue_max']}, "
                  f"the {f['drain_left']} left drained in {f['drain_s']:.1f} s after the last upload ({f['drain_rate']:.2f}/s), RSS {f['rush_rss_mb']:.0f} MB")
            print(f"  queue (time: queued + running): {q}")
            for e in f["rush_errors"]:
                print("  error:", e)
    svg(rows, os.path.join(root, "docs", "src", "benchmarks", "scale.svg"))
    print("figure: docs/src/benchmarks/scale.svg")


if __name__ == "__main__" and sys.argv[1:2] == ["--plot"]:
    # The table and figure again from the logs of earlier runs (their "engine size: {...}"
    # lines; the rush's queue samples are not in them).
    rows = []
    for path in sys.argv[2:]:
        for line in open(path):
            if line.startswith(("sqlite ", "postgres ")) and ": {" in line:
                rows.append(json.loads(line[line.index("{"):]))
    report(rows)
elif __name__ == "__main__":
    sizes = (sys.argv[1] if len(sys.argv) > 1 else "1k,10k,100k").split(",")
    engines = os.environ.get("SLAMBOARD_SCALE_ENGINES", "sqlite,postgres").split(",")
    RUSH_SIZE = sizes[-1]
    if "postgres" in engines and not (os.path.exists(f"{PGBIN}/postgres") and os.geteuid() == 0):
        sys.exit("the PostgreSQL runs need postgresql-15 and root (SLAMBOARD_SCALE_ENGINES=sqlite skips them)")
    subprocess.run(["cargo", "build", "--release", "--quiet", "-p", "slamboard-server"], cwd=root, check=True)
    # The binary measured is a copy: a build during the run does not change it under the run.
    keep = tempfile.mkdtemp(prefix="slamboard-scale-bin.")
    binary = shutil.copy(binary, os.path.join(keep, "slamboard"))
    http_load(SLAMBOARD_LOAD_PROBE_SECONDS="1")
    rows = []
    with (postgres() if "postgres" in engines else contextlib.nullcontext()) as pg:
        for engine in engines:
            for size in sizes:
                f = run(engine, size, pg)
                rows.append(f)
                print(f"{engine} {size}: " + json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in f.items() if k != "queue"}), flush=True)
    report(rows)
