# The scaled setup (the book: docs/src/operators/scale-out.md): PostgreSQL, an S3 server
# (MinIO), a one-shot migration, two web replicas behind nginx, and two evaluator workers.
# Every slamboard process has its own scratch data directory (never shared: each takes a lock
# on it). The passwords come from docker/.env (copy docker/.env.example and change them);
# none is in this file. Start from the repository root:
#   cp docker/.env.example docker/.env && $EDITOR docker/.env
#   docker compose -f docker/compose.scaled.yaml --env-file docker/.env up --build
# The site is then at http://localhost:8080 (nginx, round robin, no sticky sessions). Every
# slamboard service runs one image (`image:` names it), built once. docker/test.sh runs this
# file with podman-compose (docker/test/compose.scaled.test.yaml adapts it to the test machine).
#
# Connection budget (PostgreSQL's max_connections is 100 here): 2 replicas x 10 pooled + 2
# workers x 4 pooled + 1 listener per process (4) + 1 migration = 33.
x-slamboard: &slamboard
  image: ${SLAMBOARD_IMAGE:-slamboard:latest}
  build:
    context: ..
    dockerfile: docker/Dockerfile
  environment: &env
    SLAMBOARD_DATABASE_URL: postgres://slamboard:${POSTGRES_PASSWORD:?set it in docker/.env}@db:5432/slamboard
    SLAMBOARD_STORE: s3://slamboard
    SLAMBOARD_S3_ENDPOINT: http://s3:9000
    SLAMBOARD_S3_REGION: us-east-1
    SLAMBOARD_S3_ALLOW_HTTP: "true"
    AWS_ACCESS_KEY_ID: slamboard
    AWS_SECRET_ACCESS_KEY: ${S3_SECRET_KEY:?set it in docker/.env}
    SLAMBOARD_DATA_DIR: /data
    SLAMBOARD_LOG_FORMAT: json
  restart: unless-stopped

services:
  db:
    image: postgres:15
    environment:
      POSTGRES_USER: slamboard
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set it in docker/.env}
      POSTGRES_DB: slamboard
    command: ["postgres", "-c", "max_connections=100"]
    volumes: [pg-data:/var/lib/postgresql/data]
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "slamboard"]
      interval: 2s
      retries: 30

  s3:
    image: minio/minio
    command: ["server", "/data"]
    environment:
      MINIO_ROOT_USER: slamboard
      MINIO_ROOT_PASSWORD: ${S3_SECRET_KEY:?set it in docker/.env}
    volumes: [s3-data:/data]
    healthcheck:
      test: ["CMD", "mc", "ready", "local"]
      interval: 2s
      retries: 30

  # The bucket, private (no anonymous access: ground truth never gets a public URL).
  bucket:
    image: minio/mc
    depends_on: { s3: { condition: service_healthy } }
    environment:
      S3_SECRET_KEY: ${S3_SECRET_KEY:?set it in docker/.env}
    entrypoint: ["sh", "-c", "mc alias set s3 http://s3:9000 slamboard \"$$S3_SECRET_KEY\" && mc mb --ignore-existing s3/slamboard && mc anonymous set none s3/slamboard"]
    restart: "no"

  migrate:
    <<: *slamboard
    command: ["migrate"]
    depends_on: { db: { condition: service_healthy } }
    restart: "no"

  web1: &web
    <<: *slamboard
    command: ["serve"]
    environment:
      <<: *env
      SLAMBOARD_BIND: 0.0.0.0:8080
      SLAMBOARD_MIGRATE: skip
      SLAMBOARD_IN_PROCESS_WORKER: "false"
      SLAMBOARD_DB_MAX_CONNECTIONS: "10"
      # The client address comes from nginx's X-Forwarded-For, and only from nginx.
      SLAMBOARD_TRUSTED_PROXIES: 172.28.0.10/32
      SLAMBOARD_PUBLIC_URL: http://localhost:8080
    volumes: [web1-scratch:/data]
    depends_on:
      migrate: { condition: service_completed_successfully }
      bucket: { condition: service_completed_successfully }
  web2:
    <<: *web
    volumes: [web2-scratch:/data]

  worker1: &worker
    <<: *slamboard
    command: ["worker"]
    environment: &worker-env
      <<: *env
      SLAMBOARD_MIGRATE: skip
      SLAMBOARD_DB_MAX_CONNECTIONS: "4"
      SLAMBOARD_CACHE_LIMIT_MB: "2048"
      # Each worker's name in the queue's records and the registry (the default,
      # <hostname>-<pid>, would be a container id and PID 1).
      SLAMBOARD_WORKER_NAME: worker1
    volumes: [worker1-cache:/data]
    depends_on:
      migrate: { condition: service_completed_successfully }
      bucket: { condition: service_completed_successfully }
    healthcheck: { disable: true }
    # On SIGTERM a worker gives its job back to the queue at once (the other worker scores
    # it); the grace period leaves time for that and for the database to close, well past
    # compose's 10 s default.
    stop_grace_period: 60s
  worker2:
    <<: *worker
    environment:
      <<: *worker-env
      SLAMBOARD_WORKER_NAME: worker2
    volumes: [worker2-cache:/data]

  proxy:
    image: nginx:1.27
    volumes: [./nginx.conf:/etc/nginx/nginx.conf:ro]
    ports: ["8080:8080"]
    networks:
      default: { ipv4_address: 172.28.0.10 }
    # Traffic once a replica is ready (the image's HEALTHCHECK asks /readyz).
    depends_on:
      web1: { condition: service_healthy }
      web2: { condition: service_healthy }

networks:
  default:
    ipam:
      config: [{ subnet: 172.28.0.0/24 }]

volumes:
  pg-data:
  s3-data:
  web1-scratch:
  web2-scratch:
  worker1-cache:
  worker2-cache:
