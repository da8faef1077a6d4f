"""What the HTTP benchmarks share: JSON calls, multipart bodies, a release `slamboard serve`
started on a free 127.0.0.1 port, the open-loop load generator (tests/benches/http_load.rs),
nginx as a control, and throwaway PostgreSQL and S3 (moto) servers. Standard library only."""
import contextlib, io, json, os, re, shutil, socket, subprocess, tempfile, threading, time, urllib.request

root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PGBIN = "/usr/lib/postgresql/15/bin"


def call(method, url, body=None, token=None, ctype="application/json"):
    """One request; the JSON answer (raises on an error status)."""
    req = urllib.request.Request(url, data=body, method=method)
    if body is not None:
        req.add_header("Content-Type", ctype)
    if token:
        req.add_header("Authorization", f"Bearer {token}")
    with urllib.request.urlopen(req, timeout=120) as r:
        return json.loads(r.read())


def multipart(fields, files):
    """(body, content type) of a form with text `fields` and `files` as (field, file name, bytes)."""
    b = "bench-boundary-5b1f"
    out = io.BytesIO()
    for k, v in fields.items():
        out.write(f'--{b}\r\nContent-Disposition: form-data; name="{k}"\r\n\r\n{v}\r\n'.encode())
    for k, name, data in files:
        out.write(f'--{b}\r\nContent-Disposition: form-data; name="{k}"; filename="{name}"\r\n\r\n'.encode() + data + b"\r\n")
    out.write(f"--{b}--\r\n".encode())
    return out.getvalue(), f"multipart/form-data; boundary={b}"


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(binary, data_dir, log=subprocess.DEVNULL, args=()):
    """`slamboard serve` on a free port (with extra `args`), once it answers /healthz:
    (process, base URL)."""
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    server = subprocess.Popen([binary, "serve", "--data-dir", data_dir, "--bind", f"127.0.0.1:{port}", *args], stdout=log, stderr=log)
    for _ in range(200):
        try:
            call("GET", f"{base}/healthz")
            break
        except OSError:
            time.sleep(0.05)
    return server, base


def rss_mb(pid):
    """The resident memory of process `pid`, MB (0 when it has gone)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return 0.0


_http_load = []


def http_load(**env):
    """Runs the open-loop generator (built once, then run as a binary: a source edited during
    a benchmark is not rebuilt under it) with `env`; its report lines."""
    if not _http_load:
        out = subprocess.run(["cargo", "bench", "--no-run", "--message-format=json", "-p", "slamboard-tests", "--bench", "http_load"], cwd=root, capture_output=True, text=True, check=True).stdout
        for line in out.splitlines():
            m = json.loads(line)
            if m.get("reason") == "compiler-artifact" and m.get("executable") and m["target"]["name"] == "http_load":
                _http_load.append(m["executable"])
    out = subprocess.run([_http_load[0], "--bench"], cwd=os.path.join(root, "tests"), env=dict(os.environ, **env), capture_output=True, text=True, check=True).stdout
    return "\n".join(l for l in out.splitlines() if l.startswith("http_load"))


def open_loop(url, accept_encoding=None):
    extra = {"SLAMBOARD_LOAD_ACCEPT_ENCODING": accept_encoding} if accept_encoding else {}
    line = http_load(SLAMBOARD_LOAD_URL=url, SLAMBOARD_LOAD_RATE="2000", SLAMBOARD_LOAD_SECONDS="10", SLAMBOARD_LOAD_CONNECTIONS="32", **extra)
    return line[len("http_load: "):]


def server_histograms(base):
    """The server's request-duration histogram per route, from /metrics: {route: {le: count}}."""
    text = urllib.request.urlopen(f"{base}/metrics", timeout=30).read().decode()
    out = {}
    for route, le, n in re.findall(r'^slamboard_http_request_duration_seconds_bucket\{route="([^"]*)",le="([^"]*)"\} (\d+)', text, re.M):
        out.setdefault(route, {})[le] = int(n)
    return out


@contextlib.contextmanager
def nginx_control(files):
    """nginx serving `files` ({name: bytes}: the stylesheet and the leaderboard JSON as our server
    answered it), for the same open-loop load: what a server that is not ours gets from this
    machine for the same bytes. Yields its base URL, or None (and says so) without nginx."""
    nginx = shutil.which("nginx") or (os.path.exists("/usr/sbin/nginx") and "/usr/sbin/nginx")
    if not nginx:
        print("nginx control: not run (apt-get install nginx-light to compare with nginx)")
        yield None
        return
    with tempfile.TemporaryDirectory() as d:
        os.chmod(d, 0o755)  # nginx's workers run as nobody
        for name, body in files.items():
            with open(os.path.join(d, name), "wb") as f:
                f.write(body)
            os.chmod(os.path.join(d, name), 0o644)
        port = free_port()
        temp = "".join(f" {k}_temp_path {d}/{k};" for k in ("client_body", "proxy", "fastcgi", "uwsgi", "scgi"))
        conf = os.path.join(d, "nginx.conf")
        with open(conf, "w") as f:
            f.write(f"worker_processes 2; pid {d}/nginx.pid; error_log {d}/error.log; daemon off;\n"
                    f"events {{ worker_connections 1024; }}\n"
                    f"http {{ access_log off;{temp} keepalive_requests 1000000; server {{ listen 127.0.0.1:{port}; root {d}; }} }}\n")
        proc = subprocess.Popen([nginx, "-c", conf, "-e", f"{d}/error.log"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        url = f"http://127.0.0.1:{port}"
        try:
            for _ in range(100):
                try:
                    urllib.request.urlopen(f"{url}/{next(iter(files))}", timeout=5).read()
                    break
                except OSError:
                    time.sleep(0.05)
            yield url
        finally:
            proc.terminate()
            proc.wait(timeout=30)


class Uploads:
    """Uploads from many threads at once, recorded: each one's latency and submission id, or
    its error."""

    def __init__(self, url):
        self.url, self.latencies, self.ids, self.errors = url, [], [], []
        self._lock = threading.Lock()

    def upload(self, token, body, ctype):
        t0 = time.perf_counter()
        try:
            sid = call("POST", self.url, body, token, ctype)["id"]
            with self._lock:
                self.latencies.append(time.perf_counter() - t0)
                self.ids.append((sid, token))
        except Exception as e:  # noqa: BLE001 - counted and printed
            with self._lock:
                self.errors.append(str(e))


@contextlib.contextmanager
def postgres():
    """A throwaway PostgreSQL 15 (as .ci/run starts it, without TLS): yields a function that
    creates an empty database and returns its URL, and one that gives a database's size."""
    d = tempfile.mkdtemp(prefix="slamboard-scale-pg.")
    shutil.chown(d, "postgres", "postgres")
    port = free_port()
    as_pg = ["runuser", "-u", "postgres", "--"]
    subprocess.run(as_pg + [f"{PGBIN}/initdb", "-D", f"{d}/data", "-U", "postgres", "-A", "trust", "-E", "UTF8", "--locale=C.UTF-8", "--no-sync", "-N"], check=True, stdout=subprocess.DEVNULL)
    opts = f"-p {port} -k {d} -c listen_addresses=127.0.0.1 -c max_connections=200 -c shared_buffers=256MB"
    subprocess.run(as_pg + [f"{PGBIN}/pg_ctl", "-D", f"{d}/data", "-l", f"{d}/log", "-w", "-o", opts, "start"], check=True, stdout=subprocess.DEVNULL)

    def psql(sql):
        return subprocess.run(as_pg + [f"{PGBIN}/psql", "-X", "-qAt", "-h", d, "-p", str(port), "-U", "postgres", "-c", sql], check=True, capture_output=True, text=True).stdout.strip()

    def create(name):
        psql(f"CREATE DATABASE {name}")
        return f"postgres://postgres@127.0.0.1:{port}/{name}"

    def size(name):
        return int(psql(f"SELECT pg_database_size('{name}')"))

    try:
        yield create, size
    finally:
        subprocess.run(as_pg + [f"{PGBIN}/pg_ctl", "-D", f"{d}/data", "-m", "fast", "-w", "stop"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        shutil.rmtree(d, ignore_errors=True)


@contextlib.contextmanager
def moto_s3(bucket="slamboard-bench"):
    """moto's S3 server on a free port with `bucket` made: yields the `slamboard serve` /
    `worker` options and environment that put the files there. moto_server from
    SLAMBOARD_BENCH_MOTO, else PATH (`pip install 'moto[server]'`)."""
    exe = os.environ.get("SLAMBOARD_BENCH_MOTO") or shutil.which("moto_server")
    if not exe:
        raise SystemExit("needs moto's S3 server: pip install 'moto[server]' (or set SLAMBOARD_BENCH_MOTO)")
    port = free_port()
    proc = subprocess.Popen([exe, "-H", "127.0.0.1", "-p", str(port)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    endpoint = f"http://127.0.0.1:{port}"
    try:
        for _ in range(200):
            try:
                urllib.request.urlopen(urllib.request.Request(f"{endpoint}/{bucket}", method="PUT"), timeout=2).read()
                break
            except OSError:
                time.sleep(0.05)
        env = {"AWS_ACCESS_KEY_ID": "bench", "AWS_SECRET_ACCESS_KEY": "bench", "AWS_REGION": "us-east-1"}
        args = ["--store", f"s3://{bucket}", "--s3-endpoint", endpoint, "--s3-allow-http"]
        yield args, env
    finally:
        proc.terminate()
        proc.wait()
