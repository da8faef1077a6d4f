# A stand-in for the official nginx image, from Debian's package; the configuration is
# mounted at /etc/nginx/nginx.conf as in compose.scaled.yaml.
ARG BASE=localhost/debian:bookworm-slim
FROM ${BASE}
RUN apt-get update && apt-get install -y --no-install-recommends nginx-light \
 && rm -rf /var/lib/apt/lists/*
CMD ["nginx", "-g", "daemon off;"]
