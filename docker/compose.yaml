# The server and a separate evaluator worker on one shared data volume (SQLite in WAL mode
# works across containers of one host sharing a local volume). Start from the repository
# root:
#   docker compose -f docker/compose.yaml up --build
# Both services run one image (`image:` names it), so it is built once. docker/test.sh runs
# this file with podman-compose (docker/test/compose.test.yaml adapts it to the test machine).
x-slamboard: &slamboard
  image: ${SLAMBOARD_IMAGE:-slamboard:latest}
  build:
    context: ..
    dockerfile: docker/Dockerfile
  restart: unless-stopped
  volumes:
    - slamboard-data:/data

services:
  server:
    <<: *slamboard
    command: ["serve"]
    environment:
      SLAMBOARD_BIND: 0.0.0.0:8080
      SLAMBOARD_DATA_DIR: /data
      SLAMBOARD_IN_PROCESS_WORKER: "false"
      SLAMBOARD_REGISTRATION: open
      SLAMBOARD_LOG_FORMAT: json
      # Mail (verification, password reset, notifications); the worker needs the same two
      # to queue result notifications. Unset: mail is off.
      # SLAMBOARD_SMTP_URL: smtp://user:pass@mail.example.org:587
      # SLAMBOARD_MAIL_FROM: SLAM Challenge <board@example.org>
    ports:
      - "8080:8080"
  worker:
    <<: *slamboard
    command: ["worker"]
    environment:
      SLAMBOARD_DATA_DIR: /data
      SLAMBOARD_LOG_FORMAT: json
      # Its name in the queue's records and the registry of workers (the default,
      # <hostname>-<pid>, would be the container's id and PID 1).
      SLAMBOARD_WORKER_NAME: worker
      # SLAMBOARD_SMTP_URL: smtp://user:pass@mail.example.org:587
      # SLAMBOARD_MAIL_FROM: SLAM Challenge <board@example.org>
    depends_on:
      server:
        condition: service_healthy
    healthcheck:
      disable: true
    # On SIGTERM a worker gives its job back to the queue at once (another worker, or this
    # one after a restart, scores it again); the grace period leaves time for that and for
    # the database to close, well past compose's 10 s default.
    stop_grace_period: 60s

volumes:
  slamboard-data:
