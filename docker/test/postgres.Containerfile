# A stand-in for the official postgres:15 image (no registry here), from Debian's package:
# the same POSTGRES_USER / POSTGRES_PASSWORD / POSTGRES_DB on first start, the data in
# /var/lib/postgresql/data, `postgres ARGS` as its command.
ARG BASE=localhost/debian:bookworm-slim
FROM ${BASE}
RUN apt-get update && apt-get install -y --no-install-recommends postgresql-15 \
 && rm -rf /var/lib/apt/lists/*
ENV PATH=/usr/lib/postgresql/15/bin:$PATH PGDATA=/var/lib/postgresql/data
COPY postgres-entrypoint.sh /usr/local/bin/postgres-entrypoint.sh
ENTRYPOINT ["sh", "/usr/local/bin/postgres-entrypoint.sh"]
CMD ["postgres"]
