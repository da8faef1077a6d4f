"""What the HTTP benchmarks share: JSON calls, multipart bodies, and a release `slamboard serve`
started on a free 127.0.0.1 port. Standard library only."""
import io, json, socket, subprocess, time, urllib.request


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
