# The server and a separate evaluator worker on one shared data volume (SQLite in WAL mode
# works across containers of one host sharing a local volume). Start from the repository
# root: docker compose -f docker/compose.yaml up --build
services:
  server:
    build:
      context: ..
      dockerfile: docker/Dockerfile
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
    volumes:
      - slamboard-data:/data
    restart: unless-stopped
  worker:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    command: ["worker"]
    environment:
      SLAMBOARD_DATA_DIR: /data
      SLAMBOARD_LOG_FORMAT: json
      # SLAMBOARD_SMTP_URL: smtp://user:pass@mail.example.org:587
      # SLAMBOARD_MAIL_FROM: SLAM Challenge <board@example.org>
    volumes:
      - slamboard-data:/data
    depends_on:
      server:
        condition: service_healthy
    healthcheck:
      disable: true
    restart: unless-stopped
volumes:
  slamboard-data:
