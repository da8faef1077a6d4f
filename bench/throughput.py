#!/usr/bin/env python3
"""Scoring throughput: submissions scored per minute with 1, 2 and 4 `slamboard worker`
processes (release build) on one 127.0.0.1 server (SQLite, local files: the workers share its
data directory). Each submission has three real sequences (TUM fr1/xyz, TUM fr2/desk, EuRoC
V1_02: 3,000 + 2,900 + 1,700 estimated poses against 2,990 to 16,700 GT poses) and one
synthetic sequence of POSES poses (bench/gen_pair.py), which makes a job long enough for the
workers' number to matter (the real ones alone take ~10 ms a job). All are queued before the
workers start; the time is from their start to the last `done`.

usage: bench/throughput.py [SUBMISSIONS] [POSES] [WORKERS...]   (defaults: 40, 200000, 1 2 4)

Standard library only. Scoring is CPU-bound: it scales with workers until the cores run out
(`nproc`); past that, more workers only share the same cores.
"""
import json, os, subprocess, sys, tempfile, time

from benchlib import call, multipart, start_server

N = int(sys.argv[1]) if len(sys.argv) > 1 else 40
POSES = int(sys.argv[2]) if len(sys.argv) > 2 else 200_000
COUNTS = [int(a) for a in sys.argv[3:]] or [1, 2, 4]
root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
real = os.path.join(root, "..", "shared", "data", "real")
subprocess.run(["cargo", "build", "--release", "--quiet", "-p", "slamboard-server"], cwd=root, check=True)
binary = os.path.join(root, "target", "release", "slamboard")
SEQS = [("fr1", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt"),
        ("fr2", "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt"),
        ("v102", "V102_groundtruth.csv", "V102.txt"),
        ("big", None, None)]


synthetic = tempfile.mkdtemp()
subprocess.run([sys.executable, os.path.join(root, "bench", "gen_pair.py"), str(POSES), synthetic], check=True)


def read(name):
    path = name if os.path.isabs(name) else os.path.join(real, name)
    with open(path, "rb") as f:
        return f.read()


def run(workers):
    with tempfile.TemporaryDirectory() as data_dir:
        subprocess.run([binary, "admin", "create-organiser", "--data-dir", data_dir, "--username", "org", "--password-stdin"],
                       input=b"bench-organiser-pw\n", check=True, stdout=subprocess.DEVNULL)
        server, base = start_server(binary, data_dir, args=["--in-process-worker", "false"])
        procs = []
        try:
            org = call("POST", f"{base}/api/v1/tokens", json.dumps({"username": "org", "password": "bench-organiser-pw"}).encode())["token"]
            call("POST", f"{base}/api/v1/tracks", json.dumps({"slug": "t", "name": "T", "daily_limit": None, "total_limit": None}).encode(), org)
            for slug, gt, _ in SEQS:
                body, ctype = multipart({"slug": slug}, [("file", gt, read(gt))])
                call("POST", f"{base}/api/v1/tracks/t/sequences", body, org, ctype)
            files = [("file", f"{slug}.txt", read(est)) for slug, _, est in SEQS]
            ids, per_team = [], 10  # uploads are limited to 20 a minute per team
            for team in range((N + per_team - 1) // per_team):
                user = {"username": f"bench{team}", "password": "bench-password", "team": f"Bench {team}"}
                call("POST", f"{base}/api/v1/register", json.dumps(user).encode())
                token = call("POST", f"{base}/api/v1/tokens", json.dumps(user).encode())["token"]
                for i in range(min(per_team, N - len(ids))):
                    body, ctype = multipart({"method": f"m{team}-{i}"}, files)
                    ids.append(call("POST", f"{base}/api/v1/tracks/t/submissions", body, token, ctype)["id"])
            start = time.perf_counter()
            procs = [subprocess.Popen([binary, "worker", "--data-dir", data_dir], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                     for _ in range(workers)]
            while True:
                queue = call("GET", f"{base}/api/v1/queue", token=org)
                if queue["counts"].get("done", 0) >= N:
                    break
                if time.perf_counter() - start > 600:
                    raise SystemExit(f"not done after 600 s: {queue}")
                time.sleep(0.05)
            elapsed = time.perf_counter() - start
        finally:
            for p in procs:
                p.terminate()
                p.wait()
            server.terminate()
            server.wait()
        return elapsed


SEQS[-1] = ("big", os.path.join(synthetic, "gt.txt"), os.path.join(synthetic, "est.txt"))
print(f"{N} submissions x {len(SEQS)} sequences ({POSES} synthetic poses), {os.cpu_count()} cores")
print(f"{'workers':>7} {'seconds':>8} {'per minute':>11} {'speed-up':>9}")
base_rate = None
for w in COUNTS:
    t = run(w)
    rate = N / t * 60
    base_rate = base_rate or rate
    print(f"{w:>7} {t:>8.2f} {rate:>11.1f} {rate / base_rate:>8.2f}x", flush=True)
