# docker/test.sh's adaptation of docker/compose.yaml to the test machine (podman, no registry,
# no DNS between containers): the host's network with a free port, and the demo seeded.
services:
  server:
    network_mode: host
    ports: !reset []
    environment:
      SLAMBOARD_BIND: 127.0.0.1:${SB_WEB_PORT}
      SLAMBOARD_DEMO: "true"
  worker:
    network_mode: host
