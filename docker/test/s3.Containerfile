# A stand-in S3 server for docker/test.sh (MinIO's image cannot be pulled here): moto's
# server, from PyPI, on the port given as its command's argument. Where HTTPS goes through a
# proxy with a CA of its own, docker/test.sh mounts the host's bundle at /run/host-ca.crt.
ARG BASE=localhost/debian:bookworm-slim
FROM ${BASE}
RUN apt-get update && apt-get install -y --no-install-recommends python3-venv \
 && rm -rf /var/lib/apt/lists/* \
 && python3 -m venv /opt/moto \
 && /opt/moto/bin/pip install -q $( [ -s /run/host-ca.crt ] && echo --cert /run/host-ca.crt ) 'moto[server]==5.2.7'
ENTRYPOINT ["/opt/moto/bin/moto_server", "-H", "127.0.0.1"]
CMD ["-p", "9000"]
