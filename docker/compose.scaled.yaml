# The scaled setup (README, "Replicas, workers and object storage"): PostgreSQL, an S3 server
# (MinIO), a one-shot migration, two web replicas behind nginx, and two evaluator workers.
# Every slamboard process has its own scratch data directory (never shared: each takes a lock
# on it). Start from the repository root:
#   docker compose -f docker/compose.scaled.yaml up --build
# The site is then at http://localhost:8080 (nginx, round robin, no sticky sessions).
#
# Connection budget (PostgreSQL's max_connections is 100 here): 2 replicas x 10 pooled + 2
# workers x 4 pooled + 1 listener per process (4) + 1 migration = 33.
x-slamboard: &slamboard
  build:
    context: ..
    dockerfile: docker/Dockerfile
  environment: &env
    SLAMBOARD_DATABASE_URL: postgres://slamboard:slamboard@db:5432/slamboard
    SLAMBOARD_STORE: s3://slamboard
    SLAMBOARD_S3_ENDPOINT: http://s3:9000
    SLAMBOARD_S3_REGION: us-east-1
    SLAMBOARD_S3_ALLOW_HTTP: "true"
    AWS_ACCESS_KEY_ID: slamboard
    AWS_SECRET_ACCESS_KEY: slamboard-secret
    SLAMBOARD_DATA_DIR: /data
    SLAMBOARD_LOG_FORMAT: json
  restart: unless-stopped

services:
  db:
    image: postgres:15
    environment:
      POSTGRES_USER: slamboard
      POSTGRES_PASSWORD: slamboard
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
      MINIO_ROOT_PASSWORD: slamboard-secret
    volumes: [s3-data:/data]
    healthcheck:
      test: ["CMD", "mc", "ready", "local"]
      interval: 2s
      retries: 30

  # The bucket, private (no anonymous access: ground truth never gets a public URL).
  bucket:
    image: minio/mc
    depends_on: { s3: { condition: service_healthy } }
    entrypoint: ["sh", "-c", "mc alias set s3 http://s3:9000 slamboard slamboard-secret && mc mb --ignore-existing s3/slamboard && mc anonymous set none s3/slamboard"]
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
    environment:
      <<: *env
      SLAMBOARD_MIGRATE: skip
      SLAMBOARD_DB_MAX_CONNECTIONS: "4"
      SLAMBOARD_CACHE_LIMIT_MB: "2048"
    volumes: [worker1-cache:/data]
    depends_on:
      migrate: { condition: service_completed_successfully }
      bucket: { condition: service_completed_successfully }
    healthcheck: { disable: true }
  worker2:
    <<: *worker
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
