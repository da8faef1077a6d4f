# slamboard's image. Build from the repository root:
#   docker build -f docker/Dockerfile -t slamboard .
# The base images are build arguments (the official ones by default). Where no registry can be
# reached, or the binary is built apart, the `prebuilt` target takes the binary from the
# context instead of building it (same runtime stage):
#   cargo build --release -p slamboard-server
#   podman build -f docker/Dockerfile --target prebuilt \
#     --build-arg BASE=localhost/debian:bookworm-slim -t slamboard .
# (docker/test.sh builds it so, from base images made with mmdebstrap.)
ARG BUILD_BASE=rust:1.95-slim-bookworm
ARG BASE=debian:bookworm-slim

FROM ${BUILD_BASE} AS build
WORKDIR /src
COPY . .
# The commit for slamboard_build_info (the context has no .git): --build-arg SLAMBOARD_COMMIT=...
ARG SLAMBOARD_COMMIT=unknown
RUN SLAMBOARD_COMMIT=${SLAMBOARD_COMMIT} cargo build --release --locked -p slamboard-server \
 && install -m 0755 target/release/slamboard /usr/local/bin/slamboard

# What both images share: the non-root user, the volume, the licence notices, the health check.
FROM ${BASE} AS runtime-base
RUN if ! command -v curl >/dev/null || [ ! -e /etc/ssl/certs/ca-certificates.crt ]; then \
      apt-get update \
      && apt-get install -y --no-install-recommends ca-certificates curl \
      && rm -rf /var/lib/apt/lists/*; \
    fi \
 && useradd --system --uid 10001 --home-dir /data --shell /usr/sbin/nologin slamboard \
 && mkdir -p /data && chown slamboard:slamboard /data
# The licences of the crates in the binary (also `slamboard --licences`).
COPY THIRD-PARTY-LICENSES.md /usr/share/doc/slamboard/THIRD-PARTY-LICENSES.md
USER slamboard
ENV SLAMBOARD_DATA_DIR=/data \
    SLAMBOARD_BIND=0.0.0.0:8080 \
    SLAMBOARD_LOG_FORMAT=json
VOLUME ["/data"]
EXPOSE 8080
# Healthy = ready to serve: /readyz asks the database and the store, each for at most 2 s, on
# the port of SLAMBOARD_BIND. (An orchestrator that restarts what fails its probe,
# Kubernetes' liveness, should ask /healthz instead, which the process answers alone: an
# outage of the database must not restart every replica.) A worker has no HTTP port: its
# compose service turns the check off.
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
  CMD curl -fsS "http://127.0.0.1:${SLAMBOARD_BIND##*:}/readyz" || exit 1
ENTRYPOINT ["slamboard"]
CMD ["serve"]

# The binary built on the host (`--build-arg BINARY=target/debug/slamboard` for a debug build).
FROM runtime-base AS prebuilt
ARG BINARY=target/release/slamboard
COPY ${BINARY} /usr/local/bin/slamboard

# The default: the binary built in the `build` stage.
FROM runtime-base AS runtime
COPY --from=build /usr/local/bin/slamboard /usr/local/bin/slamboard
