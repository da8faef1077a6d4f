#!/usr/bin/env python3
"""SPEC 9 benchmark: a 12-sequence submission of 10,000 poses per sequence, from the start
of its upload to its ranked row on the leaderboard JSON, against a real `slamboard serve`
on 127.0.0.1 (release build, fresh data directory, in-process worker).

usage: bench/upload_to_rank.py [RUNS]     (run from the repository root; builds the binary)

Standard library only. Prints each run's time and the median.
"""
import io, json, math, os, random, subprocess, sys, tempfile, time, zipfile

from benchlib import call, multipart, start_server

RUNS = int(sys.argv[1]) if len(sys.argv) > 1 else 5
SEQUENCES, POSES = 12, 10_000
root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
subprocess.run(["cargo", "build", "--release", "--quiet", "-p", "slamboard-server"], cwd=root, check=True)
binary = os.path.join(root, "target", "release", "slamboard")


def trajectory(seed, noise):
    rng = random.Random(seed)
    a, b, w = 5 + 10 * rng.random(), 3 + 5 * rng.random(), 0.05 + 0.05 * rng.random()
    lines = []
    for i in range(POSES):
        t = 1_700_000_000 + i * 0.01
        s = i * 0.01
        x, y, z = a * math.sin(w * s), b * math.cos(w * s), 0.3 * math.sin(0.3 * s)
        x, y, z = x + rng.gauss(0, noise), y + rng.gauss(0, noise), z + rng.gauss(0, noise)
        yaw = 0.1 * s
        lines.append(f"{t:.6f} {x:.6f} {y:.6f} {z:.6f} 0 0 {math.sin(yaw / 2):.9f} {math.cos(yaw / 2):.9f}\n")
    return "".join(lines).encode()


with tempfile.TemporaryDirectory() as data_dir:
    subprocess.run([binary, "admin", "create-organiser", "--data-dir", data_dir, "--username", "org", "--password-stdin"],
                   input=b"bench-organiser-pw\n", check=True, stdout=subprocess.DEVNULL)
    server, base = start_server(binary, data_dir)
    try:
        org = call("POST", f"{base}/api/v1/tokens", json.dumps({"username": "org", "password": "bench-organiser-pw"}).encode())["token"]
        call("POST", f"{base}/api/v1/tracks", json.dumps({"slug": "bench", "name": "Bench"}).encode(), org)
        for i in range(SEQUENCES):
            body, ctype = multipart({"slug": f"seq{i:02d}", "category": "geometric"}, [("file", f"seq{i:02d}_gt.txt", trajectory(i, 0.0))])
            call("POST", f"{base}/api/v1/tracks/bench/sequences", body, org, ctype)
        tokens = []
        for run in range(RUNS):  # one team per run, so that every run adds its own row
            user = {"username": f"bench{run}", "password": "bench-password", "team": f"Bench {run}"}
            call("POST", f"{base}/api/v1/register", json.dumps(user).encode())
            tokens.append(call("POST", f"{base}/api/v1/tokens", json.dumps(user).encode())["token"])
        zbuf = io.BytesIO()
        with zipfile.ZipFile(zbuf, "w", zipfile.ZIP_DEFLATED) as z:
            for i in range(SEQUENCES):
                z.writestr(f"seq{i:02d}.txt", trajectory(i, 0.02))
        zipped = zbuf.getvalue()
        times = []
        for run in range(RUNS):
            body, ctype = multipart({"method": f"run{run}"}, [("file", "results.zip", zipped)])
            start = time.perf_counter()
            token = tokens[run]
            sub = call("POST", f"{base}/api/v1/tracks/bench/submissions", body, token, ctype)["id"]
            while True:
                rows = call("GET", f"{base}/api/v1/tracks/bench/leaderboard")["rows"]
                if any(r["submission_id"] == sub for r in rows):
                    break
                if call("GET", f"{base}/api/v1/submissions/{sub}", token=token)["status"] == "failed":
                    sys.exit(f"submission failed: {sub}")
                time.sleep(0.01)
            times.append(time.perf_counter() - start)
            print(f"run {run + 1}: {times[-1]:.3f} s from upload to ranked row")
        times.sort()
        print(f"{SEQUENCES} sequences x {POSES} poses: median {times[len(times) // 2]:.3f} s (target < 2 s)")
    finally:
        server.terminate()
        server.wait(timeout=30)
