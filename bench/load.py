#!/usr/bin/env python3
"""SPEC 9 load benchmark, against a release `slamboard serve` on 127.0.0.1 only.

1. Leaderboard with 1,000 entries (seeded directly into the database: 1,000 teams with one
   done submission each on a 4-sequence track): `wrk` on the JSON and on the page, 10 s
   each, 2 threads. Prints requests/s, p50 / p99 / p99.9 latency and errors.
   wrk measures the most requests/s; the open-loop generator `tests/benches/http_load.rs`
   (wrk2's method) measures p50 / p99 / p99.9 at the target rate of 2,000 req/s. Targets:
   >= 2,000 req/s, p99 < 50 ms, the JSON's p99.9 < 10 ms. The same for the 5 KB stylesheet,
   the JSON and page as a browser asks for them (gzip), and (when nginx is installed) for
   nginx serving the stylesheet's, the JSON's and the page's bytes: a control for what the
   machine allows answers of those sizes. Before all of it, a 10 s probe counts how often the
   host stalls a spinning thread.
2. 50 teams uploading at once (one 4-sequence submission of 2,000 poses per file each):
   time to accept all 50, and until all 50 are scored; p50 / p99 of the upload requests.

usage: [SLAMBOARD_LOAD_ROUNDS=3] bench/load.py   (needs wrk: apt-get install wrk; nginx-light
       for the control; run from the repository root)
Bounded: every phase has a fixed duration or count, and the server is stopped at the end.
"""
import hashlib, io, json, math, os, random, re, shutil, sqlite3, subprocess, sys, tempfile, threading, time
import urllib.request, zipfile

from benchlib import Uploads, call, http_load, multipart, nginx_control, open_loop, server_histograms, start_server

root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if not shutil.which("wrk"):
    sys.exit("needs wrk (apt-get install wrk)")
subprocess.run(["cargo", "build", "--release", "--quiet", "-p", "slamboard-server"], cwd=root, check=True)
subprocess.run(["cargo", "bench", "--no-run", "--quiet", "-p", "slamboard-tests", "--bench", "http_load"], cwd=root, check=True)
binary = os.path.join(root, "target", "release", "slamboard")
SEQS = ["geo-1", "geo-2", "vis-1", "mix-1"]
ENTRIES, UPLOADERS, POSES = 1000, 50, 2000
ROUNDS = max(1, min(10, int(os.environ.get("SLAMBOARD_LOAD_ROUNDS", "3"))))


def tum(seed, noise):
    rng = random.Random(seed)
    out = []
    for i in range(POSES):
        s = i * 0.01
        x, y = 5 * math.sin(0.1 * s) + rng.gauss(0, noise), 3 * math.cos(0.1 * s) + rng.gauss(0, noise)
        out.append(f"{1_700_000_000 + s:.6f} {x:.6f} {y:.6f} 0.1 0 0 {math.sin(s / 20):.9f} {math.cos(s / 20):.9f}\n")
    return "".join(out).encode()


def wrk(url, connections):
    out = subprocess.run(["wrk", "-t2", f"-c{connections}", "-d10s", "--latency", url], capture_output=True, text=True, check=True).stdout
    rps = float(re.search(r"Requests/sec:\s+([\d.]+)", out).group(1))
    lat = dict(re.findall(r"^\s+(50|99)%\s+(\S+)", out, re.M))
    errors = re.search(r"Non-2xx or 3xx responses: (\d+)", out)
    sock = re.search(r"Socket errors: (.*)", out)
    return rps, lat.get("50"), lat.get("99"), int(errors.group(1)) if errors else 0, sock.group(1) if sock else "none"


# The machine check, before anything runs: how often the host stalls a running thread.
print(http_load(SLAMBOARD_LOAD_PROBE_SECONDS="10"))
with tempfile.TemporaryDirectory() as data_dir:
    subprocess.run([binary, "admin", "create-organiser", "--data-dir", data_dir, "--username", "org", "--password-stdin"], input=b"load-organiser-pw\n", check=True, stdout=subprocess.DEVNULL)
    subprocess.run([binary, "admin", "create-track", "--data-dir", data_dir, "--slug", "load", "--name", "Load"], check=True, stdout=subprocess.DEVNULL)
    log = open(os.environ.get("SLAMBOARD_LOAD_LOG", os.devnull), "w")
    server, base = start_server(binary, data_dir, log)
    try:
        org = call("POST", f"{base}/api/v1/tokens", json.dumps({"username": "org", "password": "load-organiser-pw"}).encode())["token"]
        for i, slug in enumerate(SEQS):
            body, ct = multipart({"slug": slug, "category": slug.split("-")[0]}, [("file", f"{slug}.txt", tum(i, 0.0))])
            call("POST", f"{base}/api/v1/tracks/load/sequences", body, org, ct)
        # Seed 1,000 entries straight into the database (teams, users, done submissions, results).
        db = sqlite3.connect(os.path.join(data_dir, "slamboard.db"), timeout=30)
        track_id = db.execute("SELECT id FROM tracks WHERE slug = 'load'").fetchone()[0]
        seq_ids = [r[0] for r in db.execute("SELECT id FROM sequences WHERE track_id = ? ORDER BY id", (track_id,))]
        now = int(time.time() * 1000)
        rng = random.Random(7)
        with db:
            for i in range(ENTRIES):
                team = db.execute("INSERT INTO teams (name, invite_code, created_at) VALUES (?, 'x', ?)", (f"Seed {i:04d}", now)).lastrowid
                user = db.execute("INSERT INTO users (username, password_hash, created_at) VALUES (?, 'x', ?)", (f"seed{i:04d}", now)).lastrowid
                db.execute("INSERT INTO team_members (team_id, user_id, joined_at) VALUES (?, ?, ?)", (team, user, now))
                sid = hashlib.sha1(str(i).encode()).hexdigest()[:24]
                db.execute("INSERT INTO submissions (id, track_id, team_id, user_id, method, status, created_at, finished_at) VALUES (?, ?, ?, ?, ?, 'done', ?, ?)", (sid, track_id, team, user, f"Method {i}", now - i, now))
                scoring = db.execute("INSERT INTO scorings (submission_id, status, params, evaluator_version, created_at) VALUES (?, 'done', '{}', 'seed', ?)", (sid, now)).lastrowid
                db.execute("UPDATE submissions SET scoring_id = ? WHERE id = ?", (scoring, sid))
                for q in seq_ids:
                    if i % 10 == 9 and q == seq_ids[-1]:
                        continue  # every tenth entry is incomplete
                    db.execute("INSERT INTO results (scoring_id, submission_id, sequence_id, status, ate, r_p, r_r) VALUES (?, ?, ?, 'done', ?, ?, ?)",
                               (scoring, sid, q, rng.uniform(0.01, 2.0), rng.uniform(0, 1), rng.uniform(0, 1)))
            tokens = []
            for i in range(UPLOADERS):
                team = db.execute("INSERT INTO teams (name, invite_code, created_at) VALUES (?, 'x', ?)", (f"Uploader {i:02d}", now)).lastrowid
                user = db.execute("INSERT INTO users (username, password_hash, created_at) VALUES (?, 'x', ?)", (f"up{i:02d}", now)).lastrowid
                db.execute("INSERT INTO team_members (team_id, user_id, joined_at) VALUES (?, ?, ?)", (team, user, now))
                secret = f"slb_load_{i:02d}_" + hashlib.sha256(str(i).encode()).hexdigest()
                db.execute("INSERT INTO api_tokens (user_id, token_hash, prefix, created_at) VALUES (?, ?, ?, ?)", (user, hashlib.sha256(secret.encode()).hexdigest(), secret[:12], now))
                tokens.append(secret)
        db.close()
        rows = len(call("GET", f"{base}/api/v1/tracks/load/leaderboard")["rows"])
        print(f"leaderboard entries: {rows}")
        targets = [("leaderboard JSON", f"{base}/api/v1/tracks/load/leaderboard"), ("leaderboard page", f"{base}/tracks/load"), ("stylesheet", f"{base}/static/style.css")]
        for name, url in targets:
            rps, p50, p99, errors, sock = wrk(url, 32)
            print(f"{name:<17} wrk, 32 conns, as fast as it goes: {rps:8.0f} req/s   p50 {p50:>8}   p99 {p99:>8}   non-2xx {errors}   socket errors {sock}")
        # Open loop, ROUNDS rounds of every target in turn (the machine's stalls come and go,
        # so one run of each says little): every run, then min / median / max of the p99.
        p99s, p999s = {}, {}
        hist_before = server_histograms(base)
        # nginx serves the same bytes: the stylesheet, and the JSON as our server answered it
        # (a control for the 600 KB answer's tail, which the loopback's bandwidth bounds).
        served = {"style.css": urllib.request.urlopen(f"{base}/static/style.css", timeout=30).read(),
                  "leaderboard.json": urllib.request.urlopen(f"{base}/api/v1/tracks/load/leaderboard", timeout=30).read(),
                  "page.html": urllib.request.urlopen(f"{base}/tracks/load", timeout=30).read()}
        # The JSON is also asked for as a browser asks (Accept-Encoding: gzip, deflate, br,
        # zstd): the body then comes compressed, as it is read, not decoded.
        browser = "gzip, deflate, br, zstd"
        loop_targets = [(name, url, None) for name, url in targets] + [("JSON, as browser", targets[0][1], browser), ("page, as browser", targets[1][1], browser)]
        with nginx_control(served) as nginx_url:
            if nginx_url:
                loop_targets.append(("nginx, stylesheet", f"{nginx_url}/style.css", None))
                loop_targets.append(("nginx, JSON", f"{nginx_url}/leaderboard.json", None))
                # The page's very bytes too: what this machine allows an answer of its size.
                loop_targets.append(("nginx, page", f"{nginx_url}/page.html", None))
            for r in range(ROUNDS):
                for name, url, accept_encoding in loop_targets:
                    line = open_loop(url, accept_encoding)
                    p99s.setdefault(name, []).append(float(re.search(r"p99 ([\d.]+) ms", line).group(1)))
                    p999s.setdefault(name, []).append(float(re.search(r"p99\.9 ([\d.]+) ms", line).group(1)))
                    print(f"{name:<17} open loop at 2,000 req/s, round {r + 1}: {line}")
        # What the server itself took (its own histogram, handler start to response ready),
        # over every open-loop round: the part of the tail that is ours.
        hist_after = server_histograms(base)
        for route in ("/api/v1/tracks/{track}/leaderboard", "/tracks/{track}", "/static/style.css"):
            after, before = hist_after.get(route, {}), hist_before.get(route, {})
            diff = {le: after[le] - before.get(le, 0) for le in after}
            total = diff.get("+Inf", 0)
            if total:
                within = ", ".join(f"{diff[le] / total * 100:.2f} % within {float(le) * 1000:g} ms" for le in ("0.001", "0.005", "0.05") if le in diff)
                print(f"server-side time of {route} over the open-loop rounds ({total} requests): {within}")
        for name, values in p99s.items():
            v = sorted(values)
            print(f"{name:<17} open-loop p99 over {len(v)} rounds: min {v[0]:.1f} ms, median {v[len(v) // 2]:.1f} ms, max {v[-1]:.1f} ms")
            w = sorted(p999s[name])
            print(f"{name:<17} open-loop p99.9 over {len(w)} rounds: min {w[0]:.1f} ms, median {w[len(w) // 2]:.1f} ms, max {w[-1]:.1f} ms (target < 10)")
        # 50 teams upload at once.
        zbuf = io.BytesIO()
        with zipfile.ZipFile(zbuf, "w", zipfile.ZIP_DEFLATED) as z:
            for i, slug in enumerate(SEQS):
                z.writestr(f"{slug}.txt", tum(i, 0.02))
        body, ct = multipart({"method": "concurrent"}, [("file", "results.zip", zbuf.getvalue())])
        uploads = Uploads(f"{base}/api/v1/tracks/load/submissions")
        latencies, ids, errors = uploads.latencies, uploads.ids, uploads.errors
        start = time.perf_counter()
        threads = [threading.Thread(target=uploads.upload, args=(t, body, ct)) for t in tokens]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        accepted = time.perf_counter() - start
        deadline = time.time() + 300
        pending = set(ids)
        while pending and time.time() < deadline:
            for sid, token in list(pending):
                if call("GET", f"{base}/api/v1/submissions/{sid}", token=token)["status"] in ("done", "failed"):
                    pending.discard((sid, token))
            time.sleep(0.2)
        scored = time.perf_counter() - start
        latencies.sort()
        p = lambda q: latencies[min(len(latencies) - 1, int(q * len(latencies)))] if latencies else float("nan")
        print(f"50 concurrent uploads: {len(ids)} accepted, {len(errors)} errors, all accepted in {accepted:.2f} s, "
              f"upload p50 {p(0.5) * 1000:.0f} ms p99 {p(0.99) * 1000:.0f} ms, all scored after {scored:.2f} s, {len(pending)} unfinished")
        for e in errors[:5]:
            print("  error:", e)
    finally:
        server.terminate()
        server.wait(timeout=30)
