#!/usr/bin/env bash
# Schemathesis against the demo server: generated requests to every operation of the served
# OpenAPI document, as a visitor and as the demo's organiser, with the response-conformance
# checks (schema, status code, content type) and no server errors. Bounded in examples and
# time; the seed is printed, so a failure can be replayed (`--seed`).
# Usage: .ci/schemathesis.sh SLAMBOARD_BINARY SCRATCH_DIR
set -euo pipefail
bin=$1
scratch=$2
ST_VENV="${XDG_CACHE_HOME:-$HOME/.cache}/slamboard-ci/schemathesis-4.32.5"
if [ ! -x "$ST_VENV/bin/st" ]; then
  python3 -m venv "$ST_VENV"
  "$ST_VENV/bin/pip" install -q 'schemathesis==4.32.5'
fi
port=18600
while (echo >"/dev/tcp/127.0.0.1/$port") 2>/dev/null; do port=$((port + 1)); done
data="$scratch/schemathesis-data"
mkdir -p "$data"
"$bin" serve --demo --data-dir "$data" --bind "127.0.0.1:$port" >"$scratch/schemathesis-server.log" 2>&1 &
server=$!
trap 'kill $server 2>/dev/null || true' EXIT
# A failed run shows what the server logged last (it says whether the server died or stalled).
failed() {
  echo "error: schemathesis failed; the server's last log lines (is it alive: $(kill -0 $server 2>/dev/null && echo yes || echo no)):" >&2
  grep -v ' INFO ' "$scratch/schemathesis-server.log" | tail -20 >&2
  tail -5 "$scratch/schemathesis-server.log" >&2
  exit 1
}
base="http://127.0.0.1:$port"
for _ in $(seq 1 60); do
  curl -fsS -o /dev/null "$base/readyz" 2>/dev/null && break
  sleep 0.5
done
password=$(sed -n 's/^password: //p' "$data/demo-organiser.txt")
token=$(curl -fsS -X POST "$base/api/v1/tokens" -H 'content-type: application/json' \
  -d "{\"username\":\"organiser\",\"password\":\"$password\"}" | python3 -c 'import json,sys; print(json.load(sys.stdin)["token"])')
checks=response_schema_conformance,status_code_conformance,content_type_conformance,not_a_server_error
seed=${SCHEMATHESIS_SEED:-20261224}
echo "schemathesis: seed $seed"
# Its cache (.schemathesis/) goes to the scratch directory, not the repository.
cd "$scratch"
# As a visitor.
"$ST_VENV/bin/st" run "$base/api/openapi.json" -c "$checks" -n 25 --max-time 60 --seed "$seed" \
  --no-color --warnings off || failed
# As the organiser, without the operations that would end the run's own token or account
# (log out everywhere, revoking tokens, disabling users); everything else may change the demo.
"$ST_VENV/bin/st" run "$base/api/openapi.json" -c "$checks" -n 25 --max-time 120 --seed "$seed" \
  --no-color --warnings off -H "Authorization: Bearer $token" \
  --exclude-operation-id post_api_v1_account_logout-everywhere \
  --exclude-operation-id delete_api_v1_tokens__id_ \
  --exclude-operation-id patch_api_v1_users__id_ || failed
# Still signed in at the end: the organiser's run tested what it meant to.
curl -fsS -o /dev/null -H "Authorization: Bearer $token" "$base/api/v1/account" \
  || { echo "error: the organiser's token stopped working during the run" >&2; exit 1; }
