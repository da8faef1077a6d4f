# docker/test.sh's adaptation of docker/compose.scaled.yaml to the test machine (podman, no
# registry, no DNS between containers): stand-in images for PostgreSQL, the S3 server and
# nginx built from Debian's packages, the host's network with free ports, nginx running the
# shipped docker/nginx.conf with its two `server` lines and `listen` port replaced, and every
# evaluation slowed by the crash tests' hook so that a job can be caught mid-way.
x-test-env: &test-env
  SLAMBOARD_DATABASE_URL: postgres://slamboard:${POSTGRES_PASSWORD}@127.0.0.1:${SB_PG_PORT}/slamboard
  SLAMBOARD_S3_ENDPOINT: http://127.0.0.1:${SB_S3_PORT}

services:
  # Variables are not expanded inside `!override` (podman-compose), so the checks read the
  # ports from the containers' environment: PGPORT is also PostgreSQL's and pg_isready's own.
  db:
    image: localhost/slamboard-test-postgres:15
    network_mode: host
    environment:
      PGPORT: ${SB_PG_PORT}
    command: ["postgres", "-c", "max_connections=100", "-c", "listen_addresses=127.0.0.1"]
    healthcheck: !override
      test: ["CMD-SHELL", "pg_isready -h 127.0.0.1 -U slamboard"]
      interval: 2s
      retries: 30
  s3:
    image: localhost/slamboard-test-s3:5.2.7
    network_mode: host
    environment:
      S3_PORT: ${SB_S3_PORT}
    command: ["-p", "${SB_S3_PORT}"]
    healthcheck: !override
      test: ["CMD-SHELL", "curl -fsS -o /dev/null http://127.0.0.1:$S3_PORT/"]
      interval: 2s
      retries: 30
  bucket:
    image: localhost/debian:bookworm-slim
    network_mode: host
    environment:
      S3_PORT: ${SB_S3_PORT}
    entrypoint: !override ["sh", "-c", "curl -fsS -X PUT http://127.0.0.1:$S3_PORT/slamboard"]
  migrate:
    network_mode: host
    environment: *test-env
  web1:
    network_mode: host
    environment:
      <<: *test-env
      SLAMBOARD_BIND: 127.0.0.1:${SB_WEB1_PORT}
      SLAMBOARD_TRUSTED_PROXIES: 127.0.0.1/32
      SLAMBOARD_PUBLIC_URL: http://127.0.0.1:${SB_PROXY_PORT}
  web2:
    network_mode: host
    environment:
      <<: *test-env
      SLAMBOARD_BIND: 127.0.0.1:${SB_WEB2_PORT}
      SLAMBOARD_TRUSTED_PROXIES: 127.0.0.1/32
      SLAMBOARD_PUBLIC_URL: http://127.0.0.1:${SB_PROXY_PORT}
  worker1:
    network_mode: host
    environment:
      <<: *test-env
      SLAMBOARD_TEST_EVAL_DELAY_MS: "6000"
  worker2:
    network_mode: host
    environment:
      <<: *test-env
      SLAMBOARD_TEST_EVAL_DELAY_MS: "6000"
  proxy:
    image: localhost/slamboard-test-nginx:bookworm
    network_mode: host
    ports: !reset []
    networks: !reset {}
    # Its volume, the generated configuration, is set by a third file docker/test.sh writes
    # (podman-compose does not expand variables inside `!override`).
