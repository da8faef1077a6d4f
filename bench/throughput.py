#!/usr/bin/env python3
"""Scoring throughput: submissions scored per minute with 1, 2 and 3 evaluator workers of each
kind, database workers (`slamboard worker` with the database and store options) and HTTP
workers (`slamboard worker --server`, a worker token, their own file cache), on SQLite with
local files and on PostgreSQL with the files in S3 (moto), against one release `slamboard
serve` on 127.0.0.1 (`--in-process-worker false`). Each submission has three real sequences
(TUM fr1/xyz, TUM fr2/desk, EuRoC V1_02) and one synthetic sequence of POSES poses
(bench/gen_pair.py), which makes a job long enough for the workers' number to matter. All are
queued before the workers start; the time is from their start to the last `done`.

usage: bench/throughput.py [SUBMISSIONS] [POSES] [WORKERS...]   (defaults: 20, 400000, 1 2 3)
       SLAMBOARD_THROUGHPUT_ENGINES=sqlite,postgres  SLAMBOARD_THROUGHPUT_KINDS=database,http
       (postgres needs root and postgresql-15, as bench/scale.py; S3 needs moto's server:
       pip install 'moto[server]', or SLAMBOARD_BENCH_MOTO=path/to/moto_server)

Standard library only. Scoring is CPU-bound: on a machine of `nproc` cores it scales with the
workers until they run out, and the server, the database, moto and the benchmark share those
cores; past that, more workers only share them.
"""
import contextlib, json, os, subprocess, sys, tempfile, time

from benchlib import PGBIN, call, moto_s3, multipart, postgres, start_server

N = int(sys.argv[1]) if len(sys.argv) > 1 else 20
POSES = int(sys.argv[2]) if len(sys.argv) > 2 else 400_000
COUNTS = [int(a) for a in sys.argv[3:]] or [1, 2, 3]
ENGINES = os.environ.get("SLAMBOARD_THROUGHPUT_ENGINES", "sqlite,postgres").split(",")
KINDS = os.environ.get("SLAMBOARD_THROUGHPUT_KINDS", "database,http").split(",")
root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
real = os.path.join(root, "..", "shared", "data", "real")
subprocess.run(["cargo", "build", "--release", "--quiet", "-p", "slamboard-server"], cwd=root, check=True)
binary = os.path.join(root, "target", "release", "slamboard")
synthetic = tempfile.mkdtemp()
subprocess.run([sys.executable, os.path.join(root, "bench", "gen_pair.py"), str(POSES), synthetic], check=True)
SEQS = [("fr1", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt"),
        ("fr2", "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt"),
        ("v102", "V102_groundtruth.csv", "V102.txt"),
        ("big", os.path.join(synthetic, "gt.txt"), os.path.join(synthetic, "est.txt"))]


def read(name):
    path = name if os.path.isabs(name) else os.path.join(real, name)
    with open(path, "rb") as f:
        return f.read()


def seed(base, org):
    """Track `t` with the four sequences and N queued submissions (10 a team: uploads are
    limited to 20 a minute per team)."""
    call("POST", f"{base}/api/v1/tracks", json.dumps({"slug": "t", "name": "T", "daily_limit": None, "total_limit": None}).encode(), org)
    for slug, gt, _ in SEQS:
        body, ctype = multipart({"slug": slug}, [("file", os.path.basename(gt), read(gt))])
        call("POST", f"{base}/api/v1/tracks/t/sequences", body, org, ctype)
    files = [("file", f"{slug}.txt", read(est)) for slug, _, est in SEQS]
    done, per_team = 0, 10
    for team in range((N + per_team - 1) // per_team):
        user = {"username": f"bench{team}", "password": "bench-password", "team": f"Bench {team}"}
        call("POST", f"{base}/api/v1/register", json.dumps(user).encode())
        token = call("POST", f"{base}/api/v1/tokens", json.dumps(user).encode())["token"]
        for i in range(min(per_team, N - done)):
            body, ctype = multipart({"method": f"m{team}-{i}"}, files)
            call("POST", f"{base}/api/v1/tracks/t/submissions", body, token, ctype)
            done += 1


def run(engine, kind, workers, store_args, database_url):
    """Seconds from the workers' start to the N-th `done`."""
    with tempfile.TemporaryDirectory() as data_dir:
        data = ["--data-dir", data_dir, *store_args] + (["--database-url", database_url] if database_url else [])
        subprocess.run([binary, "admin", "create-organiser", *data, "--username", "org", "--password-stdin"],
                       input=b"bench-organiser-pw\n", check=True, stdout=subprocess.DEVNULL)
        server, base = start_server(binary, data_dir, args=["--in-process-worker", "false", *data[2:]])
        procs, caches = [], []
        try:
            org = call("POST", f"{base}/api/v1/tokens", json.dumps({"username": "org", "password": "bench-organiser-pw"}).encode())["token"]
            seed(base, org)
            env = dict(os.environ)
            if kind == "http":
                env["SLAMBOARD_WORKER_TOKEN"] = call("POST", f"{base}/api/v1/worker-tokens", json.dumps({"name": "bench"}).encode(), org)["token"]
            start = time.perf_counter()
            for w in range(workers):
                name = ["--worker-name", f"bench-{kind}-{w + 1}"]
                if kind == "http":
                    caches.append(tempfile.TemporaryDirectory())
                    cmd = [binary, "worker", "--server", base, "--data-dir", caches[-1].name, *name]
                elif database_url:
                    # With PostgreSQL and S3 each process has its own data directory (its cache).
                    caches.append(tempfile.TemporaryDirectory())
                    cmd = [binary, "worker", "--data-dir", caches[-1].name, *data[2:], *name]
                else:
                    cmd = [binary, "worker", *data, *name]
                procs.append(subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
            while True:
                gone = [p.args for p in procs if p.poll() is not None]
                if gone:
                    raise SystemExit(f"a worker stopped: {gone[0]}")
                queue = call("GET", f"{base}/api/v1/queue", token=org)
                if queue["counts"].get("done", 0) >= N:
                    break
                if queue["counts"].get("failed", 0):
                    raise SystemExit(f"a job failed: {queue}")
                if time.perf_counter() - start > 900:
                    raise SystemExit(f"not done after 900 s: {queue}")
                time.sleep(0.05)
            return time.perf_counter() - start
        finally:
            for p in procs:
                p.terminate()
                p.wait()
            server.terminate()
            server.wait()
            for c in caches:
                c.cleanup()


@contextlib.contextmanager
def engine_setup(engine):
    """(store options, a function giving a fresh database URL or None) for `engine`."""
    if engine == "sqlite":
        yield [], lambda: None
        return
    if not (os.path.exists(f"{PGBIN}/postgres") and os.geteuid() == 0):
        raise SystemExit("postgres needs root and postgresql-15 (apt-get install postgresql-15)")
    with postgres() as (create, _size), moto_s3() as (store_args, s3_env):
        os.environ.update(s3_env)
        count = iter(range(1, 1000))
        yield store_args, lambda: create(f"throughput_{next(count)}")


print(f"{N} submissions x {len(SEQS)} sequences ({POSES} synthetic poses), {os.cpu_count()} cores")
print(f"{'engine':<22} {'kind':<9} {'workers':>7} {'seconds':>8} {'per minute':>11} {'speed-up':>9}")
for engine in ENGINES:
    with engine_setup(engine) as (store_args, database):
        label = "SQLite, local files" if engine == "sqlite" else "PostgreSQL, S3 (moto)"
        for kind in KINDS:
            base_rate = None
            for w in COUNTS:
                t = run(engine, kind, w, store_args, database())
                rate = N / t * 60
                base_rate = base_rate or rate
                print(f"{label:<22} {kind:<9} {w:>7} {t:>8.2f} {rate:>11.1f} {rate / base_rate:>8.2f}x", flush=True)
