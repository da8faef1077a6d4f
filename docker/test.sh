#!/usr/bin/env bash
# Runs the shipped container files as an operator would, with podman (no Docker engine and no
# registry on the test machines; ../shared/CONTAINERS.md): builds base images from Debian's
# packages (mmdebstrap, cached), the slamboard image from docker/Dockerfile (its `prebuilt`
# target, with the binary given), stand-in images for PostgreSQL, the S3 server and nginx;
# then runs docker/compose.yaml and docker/compose.scaled.yaml with podman-compose (each with
# its docker/test/*.test.yaml adaptation: the host's network, free ports) and checks, through
# the published ports: the demo answers; an upload is scored by a worker container; the
# container's user is not root; the HEALTHCHECK reports healthy; `down` then `up` keeps the
# data; through nginx, the two workers' names differ in the queue's records and `podman stop`
# of a worker mid-job gives the job back within its grace period, the other worker finishing
# it. Removes its containers, volumes and its own slamboard image at the end.
# Usage: docker/test.sh SLAMBOARD_BINARY (e.g. target/debug/slamboard or target/release/slamboard)
set -euo pipefail
cd "$(dirname "$0")/.."
binary=${1:?usage: docker/test.sh SLAMBOARD_BINARY}
[ -x "$binary" ] || { echo "error: $binary is not an executable" >&2; exit 1; }
started=$(date +%s)
say() { echo "docker/test.sh [$(( $(date +%s) - started )) s] $*"; }
fail() { echo "docker/test.sh: FAILED: $*" >&2; exit 1; }

cache="${XDG_CACHE_HOME:-$HOME/.cache}/slamboard-ci"
mkdir -p "$cache/images"
scratch=$(mktemp -d /tmp/slamboard-containers.XXXXXX)
# podman's settings for this machine, for this run only (CONTAINERS.md): no default ulimits
# (its nofile default is above the machine's hard limit) and runc (crun refuses the hybrid
# cgroup layout).
cat >"$scratch/containers.conf" <<'CONF'
[containers]
default_ulimits = []
[engine]
runtime = "runc"
CONF
export CONTAINERS_CONF="$scratch/containers.conf"

need=()
command -v podman >/dev/null || need+=(podman)
command -v runc >/dev/null || need+=(runc)
command -v mmdebstrap >/dev/null || need+=(mmdebstrap)
if [ ${#need[@]} -gt 0 ]; then
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
fi
# podman-compose from PyPI (Debian's 1.0.3 lacks !reset and !override).
PC_VENV="$cache/podman-compose-1.6.0"
if [ ! -x "$PC_VENV/bin/podman-compose" ]; then
  python3 -m venv "$PC_VENV"
  "$PC_VENV/bin/pip" install -q 'podman-compose==1.6.0'
fi

# Base and stand-in images, made once and kept (podman's store, the tarball in the cache).
base=localhost/debian:bookworm-slim
if ! podman image exists "$base"; then
  [ -s "$cache/images/bookworm-slim.tar" ] || mmdebstrap --quiet --variant=minbase \
    --include=ca-certificates,curl bookworm "$cache/images/bookworm-slim.tar"
  podman import -q "$cache/images/bookworm-slim.tar" "$base" >/dev/null
fi
stand_in() { # IMAGE CONTAINERFILE
  if ! podman image exists "$1"; then
    say "building the stand-in $1"
    # The host's CA bundle, for a machine whose HTTPS goes through a proxy with its own CA.
    local ca=()
    [ -s /etc/ssl/certs/ca-certificates.crt ] && ca=(-v /etc/ssl/certs/ca-certificates.crt:/run/host-ca.crt:ro)
    podman build -q --network host "${ca[@]}" --build-arg BASE="$base" -f "docker/test/$2" -t "$1" docker/test >/dev/null
  fi
}
stand_in localhost/slamboard-test-postgres:15 postgres.Containerfile
stand_in localhost/slamboard-test-s3:5.2.7 s3.Containerfile
stand_in localhost/slamboard-test-nginx:bookworm nginx.Containerfile
image="localhost/slamboard-test:$$"
export SLAMBOARD_IMAGE=$image
# The docker image format: the OCI one has no HEALTHCHECK.
say "building $image from docker/Dockerfile (target prebuilt, $binary)"
podman build -q --format docker --network host -f docker/Dockerfile --target prebuilt \
  --build-arg BASE="$base" --build-arg BINARY="$binary" -t "$image" . >/dev/null

projects=()
cleanup() {
  for p in "${projects[@]}"; do
    # -v: the anonymous volumes too (the image's /data where a service mounts none).
    podman ps -a --filter "label=io.podman.compose.project=$p" -q | xargs -r podman rm -f -v -t 0 >/dev/null 2>&1 || true
    podman volume ls --filter "label=io.podman.compose.project=$p" -q | xargs -r podman volume rm -f >/dev/null 2>&1 || true
    podman network ls --filter "label=io.podman.compose.project=$p" -q | xargs -r podman network rm -f >/dev/null 2>&1 || true
  done
  podman rmi -f "$image" >/dev/null 2>&1 || true
  rm -rf "$scratch"
}
trap cleanup EXIT

free_port() {
  local p=$1
  while (echo >"/dev/tcp/127.0.0.1/$p") 2>/dev/null || grep -qx "$p" "$scratch/ports" 2>/dev/null; do p=$((p + 1)); done
  echo "$p" >>"$scratch/ports"
  echo "$p"
}
wait_url() { # URL SECONDS
  local i
  for i in $(seq 1 $(( $2 * 2 ))); do
    curl -fsS -o /dev/null "$1" 2>/dev/null && return 0
    sleep 0.5
  done
  fail "$1 did not answer within $2 s"
}
json() { python3 -c "import json,sys; v=json.load(sys.stdin); print($1)"; }
container() { # PROJECT SERVICE: the container's name
  podman ps -a --filter "label=io.podman.compose.project=$1" --filter "label=io.podman.compose.service=$2" --format '{{.Names}}' | head -1
}
healthy() { # CONTAINER: runs the image's HEALTHCHECK (podman 4.3 runs it only when asked here)
  local i
  for i in $(seq 1 30); do
    podman healthcheck run "$1" >/dev/null 2>&1 && [ "$(podman inspect -f '{{.State.Health.Status}}' "$1")" = healthy ] && return 0
    sleep 1
  done
  fail "$1: the HEALTHCHECK did not report healthy"
}
gt=../shared/data/real/freiburg1_xyz-groundtruth.txt
est=../shared/data/real/freiburg1_xyz-rgbdslam.txt
[ -s "$gt" ] && [ -s "$est" ] || fail "the real test data must be at ../shared/data/real"

# Through BASE (a server or the balancer): the demo's organiser (its password from the
# container CONTAINER) makes a track with one sequence; a team registers and uploads; the
# submission's id is printed once a worker container has scored it... or, with `queued`,
# as soon as it is queued.
organiser_token() { # BASE CONTAINER
  local password
  password=$(podman exec "$2" sed -n 's/^password: //p' /data/demo-organiser.txt)
  curl -fsS -X POST "$1/api/v1/tokens" -H 'content-type: application/json' \
    -d "{\"username\":\"organiser\",\"password\":\"$password\"}" | json 'v["token"]'
}
make_track() { # BASE ORGANISER_TOKEN SLUG
  curl -fsS -o /dev/null -X POST "$1/api/v1/tracks" -H "authorization: Bearer $2" \
    -H 'content-type: application/json' -d "{\"slug\":\"$3\",\"name\":\"Container test $3\"}"
  curl -fsS -o /dev/null -X POST "$1/api/v1/tracks/$3/sequences" -H "authorization: Bearer $2" \
    -F slug=fr1 -F "file=@$gt"
}
team_token() { # BASE USER
  local password="container-test-$RANDOM-$RANDOM-pass"
  curl -fsS -o /dev/null -X POST "$1/api/v1/register" -H 'content-type: application/json' \
    -d "{\"username\":\"$2\",\"password\":\"$password\",\"team\":\"Team $2\"}"
  curl -fsS -X POST "$1/api/v1/tokens" -H 'content-type: application/json' \
    -d "{\"username\":\"$2\",\"password\":\"$password\"}" | json 'v["token"]'
}
submit() { # BASE TEAM_TOKEN TRACK: the submission's id
  cp "$est" "$scratch/fr1.txt"
  curl -fsS -X POST "$1/api/v1/tracks/$3/submissions" -H "authorization: Bearer $2" \
    -F "file=@$scratch/fr1.txt" -F method=ContainerSLAM | json 'v["id"]'
}
wait_done() { # BASE TEAM_TOKEN ID SECONDS
  local i status
  for i in $(seq 1 $(( $4 * 2 ))); do
    status=$(curl -fsS "$1/api/v1/submissions/$3" -H "authorization: Bearer $2" | json 'v["status"]')
    [ "$status" = done ] && return 0
    [ "$status" = failed ] && fail "submission $3 failed"
    sleep 0.5
  done
  fail "submission $3 was not scored within $4 s (status $status)"
}

# --- docker/compose.yaml: SQLite, one server, one worker, one volume ----------------------
p1="sbtest1-$$"
projects+=("$p1")
export SB_WEB_PORT=$(free_port 18180)
pc1() { "$PC_VENV/bin/podman-compose" -p "$p1" -f docker/compose.yaml -f docker/test/compose.test.yaml "$@"; }
say "compose.yaml: up"
pc1 up -d >"$scratch/compose1.log" 2>&1 || { cat "$scratch/compose1.log" >&2; fail "compose.yaml did not start"; }
web="http://127.0.0.1:$SB_WEB_PORT"
wait_url "$web/readyz" 60
server=$(container "$p1" server)
worker=$(container "$p1" worker)
healthy "$server"
[ "$(podman exec "$server" id -u)" != 0 ] || fail "the server runs as root"
[ "$(podman exec "$worker" id -u)" != 0 ] || fail "the worker runs as root"
podman exec "$server" test -s /usr/share/doc/slamboard/THIRD-PARTY-LICENSES.md || fail "no licence notices in the image"
curl -fsS -o "$scratch/home.html" "$web/"
grep -qi "leaderboard" "$scratch/home.html" || fail "the demo's home page"
tracks=$(curl -fsS "$web/api/v1/tracks" | json 'len(v)')
[ "$tracks" -ge 3 ] || fail "the demo's tracks: $tracks"
org=$(organiser_token "$web" "$server")
make_track "$web" "$org" ct
team=$(team_token "$web" alice)
id=$(submit "$web" "$team" ct)
wait_done "$web" "$team" "$id" 60
who=$(curl -fsS "$web/api/v1/queue" -H "authorization: Bearer $org" | json "[j['worker'] for j in v['jobs'] if j['submission_id']=='$id'][0]")
[ "$who" = worker ] || fail "the job's worker: $who (the worker container is named 'worker')"
say "compose.yaml: the demo answers, $id scored by the worker container, users not root, healthy"
pc1 down >>"$scratch/compose1.log" 2>&1
pc1 up -d >>"$scratch/compose1.log" 2>&1 || { cat "$scratch/compose1.log" >&2; fail "compose.yaml did not start again"; }
wait_url "$web/readyz" 60
status=$(curl -fsS "$web/api/v1/submissions/$id" -H "authorization: Bearer $team" | json 'v["status"]')
[ "$status" = done ] || fail "after down and up, $id is '$status'"
say "compose.yaml: down then up keeps the data"
pc1 down -v >>"$scratch/compose1.log" 2>&1

# --- docker/compose.scaled.yaml: PostgreSQL, S3, migration, 2 replicas, nginx, 2 workers ---
p2="sbtest2-$$"
projects+=("$p2")
export SB_PG_PORT=$(free_port 15432) SB_S3_PORT=$(free_port 19000) SB_WEB1_PORT=$(free_port 18181) \
  SB_WEB2_PORT=$(free_port 18182) SB_PROXY_PORT=$(free_port 18080)
SB_NGINX_CONF="$scratch/nginx.conf"
# The shipped balancer configuration, its upstreams and port this machine's.
sed -e "s/server web1:8080 /server 127.0.0.1:$SB_WEB1_PORT /" -e "s/server web2:8080 /server 127.0.0.1:$SB_WEB2_PORT /" \
  -e "s/listen 8080;/listen 127.0.0.1:$SB_PROXY_PORT;/" docker/nginx.conf >"$SB_NGINX_CONF"
grep -q "127.0.0.1:$SB_WEB2_PORT" "$SB_NGINX_CONF" || fail "docker/nginx.conf's upstreams were not found"
printf 'POSTGRES_PASSWORD=ci-%s\nS3_SECRET_KEY=ci-%s\n' "$RANDOM$RANDOM" "$RANDOM$RANDOM" >"$scratch/env"
export POSTGRES_PASSWORD
POSTGRES_PASSWORD=$(sed -n 's/^POSTGRES_PASSWORD=//p' "$scratch/env")
printf 'services:\n  proxy:\n    volumes: !override ["%s:/etc/nginx/nginx.conf:ro"]\n' "$SB_NGINX_CONF" >"$scratch/compose.nginx.yaml"
pc2() { "$PC_VENV/bin/podman-compose" -p "$p2" --env-file "$scratch/env" -f docker/compose.scaled.yaml -f docker/test/compose.scaled.test.yaml -f "$scratch/compose.nginx.yaml" "$@"; }
# podman 4.3 does not wait for `service_healthy` (podman-compose says so and goes on), so the
# services start in the order the conditions ask, each waited for here.
say "compose.scaled.yaml: up (database and store first)"
pc2 up -d db s3 >"$scratch/compose2.log" 2>&1 || { cat "$scratch/compose2.log" >&2; fail "db and s3 did not start"; }
for i in $(seq 1 60); do
  podman exec "$(container "$p2" db)" pg_isready -q -h 127.0.0.1 -p "$SB_PG_PORT" && break
  sleep 0.5
done
healthy "$(container "$p2" db)"
healthy "$(container "$p2" s3)"
pc2 up -d --no-deps bucket migrate >>"$scratch/compose2.log" 2>&1 || { cat "$scratch/compose2.log" >&2; fail "bucket and migrate did not start"; }
for s in bucket migrate; do
  [ "$(podman wait "$(container "$p2" "$s")")" = 0 ] || { podman logs "$(container "$p2" "$s")" >&2; fail "$s did not succeed"; }
done
# The demo is seeded by the first replica (an advisory lock keeps it to one).
pc2 up -d --no-deps web1 web2 worker1 worker2 proxy >>"$scratch/compose2.log" 2>&1 || { cat "$scratch/compose2.log" >&2; fail "compose.scaled.yaml did not start"; }
front="http://127.0.0.1:$SB_PROXY_PORT"
wait_url "http://127.0.0.1:$SB_WEB1_PORT/readyz" 60
wait_url "http://127.0.0.1:$SB_WEB2_PORT/readyz" 60
wait_url "$front/readyz" 30
healthy "$(container "$p2" web1)"
healthy "$(container "$p2" web2)"
# An organiser made with the admin command inside a replica's container (on the database its
# environment names), its password on standard input.
password="container-org-$RANDOM-$RANDOM-pass"
echo "$password" | podman exec -i "$(container "$p2" web1)" slamboard admin create-organiser \
  --username ci-organiser --password-stdin >/dev/null || fail "admin create-organiser in the web1 container"
org=$(curl -fsS -X POST "$front/api/v1/tokens" -H 'content-type: application/json' \
  -d "{\"username\":\"ci-organiser\",\"password\":\"$password\"}" | json 'v["token"]')
make_track "$front" "$org" cs
team=$(team_token "$front" bob)
# Two workers, two names in the registry.
names=$(curl -fsS "$front/api/v1/workers" -H "authorization: Bearer $org" | json "' '.join(sorted(w['name'] for w in v))")
[ "$names" = "worker1 worker2" ] || fail "the workers' names: '$names'"
id=$(submit "$front" "$team" cs)
# Catch the job mid-way (every evaluation is slowed to 6 s): the worker holding it.
holder=""
for i in $(seq 1 40); do
  holder=$(curl -fsS "$front/api/v1/workers" -H "authorization: Bearer $org" | json "([w['name'] for w in v if w.get('job')=='$id'] or [''])[0]")
  [ -n "$holder" ] && break
  sleep 0.25
done
if [ -z "$holder" ]; then
  curl -fsS "$front/api/v1/workers" -H "authorization: Bearer $org" >&2 || true
  curl -fsS "$front/api/v1/queue" -H "authorization: Bearer $org" >&2 || true
  for w in worker1 worker2; do podman logs --tail 20 "$(container "$p2" "$w")" >&2 || true; done
  fail "no worker took $id"
fi
grace=60
t0=$(date +%s)
podman stop -t "$grace" "$(container "$p2" "$holder")" >/dev/null
took=$(( $(date +%s) - t0 ))
code=$(podman inspect -f '{{.State.ExitCode}}' "$(container "$p2" "$holder")")
[ "$code" = 0 ] || fail "$holder exited $code on SIGTERM (killed after its grace period?)"
[ "$took" -lt "$grace" ] || fail "$holder took $took s to stop"
wait_done "$front" "$team" "$id" 90
finisher=$(curl -fsS "$front/api/v1/queue" -H "authorization: Bearer $org" | json "[j['worker'] for j in v['jobs'] if j['submission_id']=='$id'][0]")
[ -n "$finisher" ] && [ "$finisher" != "$holder" ] || fail "$id was finished by '$finisher' after $holder stopped"
say "compose.scaled.yaml: through nginx, workers '$names'; $holder stopped mid-job in $took s (exit 0), $finisher finished $id"
pc2 down -v >>"$scratch/compose2.log" 2>&1
say "passed"
