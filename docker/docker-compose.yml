# One simulated quadcopter: Zenoh router + simulator + autopilot.
#   docker-compose -f docker/docker-compose.yml up --build
# MAVLink leaves the containers towards the host (QGC on udp 14550, scripts/MAVSDK on
# udp 14540, truth observers on udp 14560); set SIL_GCS_HOST / SIL_OBSERVER_HOST to send
# elsewhere.  See docker/README.md.
version: "3.8"

x-sil-image: &sil-image
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: sil-quad:latest
  init: true
  extra_hosts:
    - "host.docker.internal:host-gateway"

services:
  zenoh:
    image: eclipse/zenoh:1.10.2
    init: true
    command: ["--config", "/zenoh-router.json5"]
    volumes:
      - ./zenoh-router.json5:/zenoh-router.json5:ro
    ports:
      - "7447:7447/tcp"
    environment:
      RUST_LOG: "${SIL_ZENOH_LOG:-info}"

  simulator:
    <<: *sil-image
    command:
      - sil-sim
      - --vehicle-id
      - "1"
      - --speed
      - "1"
      - --zenoh-connect
      - tcp/zenoh:7447
      - --truth-host
      - "${SIL_OBSERVER_HOST:-host.docker.internal}"
      - --truth-port
      - "14560"
    depends_on:
      - zenoh

  autopilot:
    <<: *sil-image
    command:
      - sil-autopilot
      - --vehicle-id
      - "1"
      - --zenoh-connect
      - tcp/zenoh:7447
      - --mavlink-host
      - "${SIL_GCS_HOST:-host.docker.internal}"
      - --gcs-port
      - "14550"
      - --api-port
      - "14540"
      - --gcs-bind-port
      - "18570"
      - --api-bind-port
      - "14580"
    ports:
      - "18570:18570/udp"
      - "14580:14580/udp"
    depends_on:
      - zenoh
