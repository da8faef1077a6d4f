# slamboard: multi-stage build. Build from the repository root:
#   docker build -f docker/Dockerfile -t slamboard .
FROM rust:1.95-slim-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p slamboard-server \
 && install -m 0755 target/release/slamboard /usr/local/bin/slamboard

FROM debian:bookworm-slim
RUN apt-get update \
 && apt-get install -y --no-install-recommends ca-certificates curl \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --home-dir /data --shell /usr/sbin/nologin slamboard \
 && mkdir -p /data && chown slamboard:slamboard /data
COPY --from=build /usr/local/bin/slamboard /usr/local/bin/slamboard
USER slamboard
ENV SLAMBOARD_DATA_DIR=/data \
    SLAMBOARD_BIND=0.0.0.0:8080 \
    SLAMBOARD_LOG_FORMAT=json
VOLUME ["/data"]
EXPOSE 8080
# Healthy = ready to serve: /readyz asks the database and the store, each for at most 2 s.
# (An orchestrator that restarts what fails its probe, Kubernetes' liveness, should ask
# /healthz instead, which the process answers alone: an outage of the database must not
# restart every replica.)
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
  CMD curl -fsS http://127.0.0.1:8080/readyz || exit 1
ENTRYPOINT ["slamboard"]
CMD ["serve"]
