# A simulated site as separate services, the way agvd meets real vehicles: the `world` service
# runs every vehicle's LMS151, NAV200 and motor board emulators (agv-sim serve) on their ports,
# and agvd connects to them by name over TCP (device URIs in docker/compose/site.json).
#
#   docker compose -f docker/compose.yaml up --build           world + agvd, UI on http://localhost:8080
#   docker compose -f docker/compose.yaml --profile wms up     ... and a WMS posting missions
#   docker compose -f docker/compose.yaml exec agvd cat /var/lib/agvd/admin.key
#
# The VDA 5050 topology (profile vda5050): each vehicle's loop in a `vehicle-N` service
# (agv-vehicle against the world's emulators) speaking VDA 5050 over the `mqtt` service (Debian's
# Mosquitto), and `agvd-vda` as their master control (UI on http://localhost:8081):
#   docker compose -f docker/compose.yaml --profile vda5050 up world mqtt vehicle-1 vehicle-2 agvd-vda
# (not with `agvd`: one client per device).
#
# tests/compose/compose_topology_test.py starts the same commands as processes on loopback.

services:
  world:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: agvd:latest
    command: ["/opt/agvd/bin/agv-sim", "serve", "--site", "/opt/agvd/docker/compose/site.json",
              "--bind", "0.0.0.0", "--base-port", "2111"]
    expose: ["2111-2116"]
    healthcheck:
      test: ["CMD", "python3", "-c", "import socket; socket.create_connection(('127.0.0.1', 2111), 2)"]
      interval: 5s
      timeout: 3s
      retries: 5
    restart: unless-stopped

  agvd:
    image: agvd:latest
    command: ["/opt/agvd/bin/agvd", "--config", "/opt/agvd/docker/compose/site.json",
              "--bind", "0.0.0.0", "--port", "8080", "--data-dir", "/var/lib/agvd",
              "--web-root", "/opt/agvd/web", "--log-format", "json"]
    depends_on:
      world:
        condition: service_healthy
    ports: ["8080:8080"]
    environment:
      AGV_ADMIN_KEY: ${AGV_ADMIN_KEY:-}
    volumes:
      - agvd-data:/var/lib/agvd
    restart: unless-stopped

  wms:
    image: agvd:latest
    profiles: ["wms"]
    command: ["python3", "/opt/agvd/scripts/agv-wms.py", "--url", "http://agvd:8080",
              "--key-file", "/var/lib/agvd/admin.key", "--rate", "4"]
    depends_on:
      agvd:
        condition: service_healthy
    environment:
      AGV_KEY: ${AGV_ADMIN_KEY:-}     # empty: the key agvd wrote to admin.key on first start
    volumes:
      - agvd-data:/var/lib/agvd:ro
    healthcheck:
      disable: true
    restart: unless-stopped

  mqtt:
    image: agvd:latest
    profiles: ["vda5050"]
    command: ["/usr/sbin/mosquitto", "-c", "/opt/agvd/docker/compose/mosquitto.conf"]
    expose: ["1883"]
    healthcheck:
      test: ["CMD", "python3", "-c", "import socket; socket.create_connection(('127.0.0.1', 1883), 2)"]
      interval: 5s
      timeout: 3s
      retries: 5
    restart: unless-stopped

  vehicle-1:
    image: agvd:latest
    profiles: ["vda5050"]
    command: ["/opt/agvd/bin/agv-vehicle", "--site", "/opt/agvd/docker/compose/site.json", "--vehicle", "agv-1",
              "--broker", "tcp://mqtt:1883", "--manufacturer", "agvd", "--serial", "agv-1",
              "--map-id", "site-vda5050"]
    depends_on:
      world:
        condition: service_healthy
      mqtt:
        condition: service_healthy
    healthcheck:
      disable: true
    restart: unless-stopped

  vehicle-2:
    image: agvd:latest
    profiles: ["vda5050"]
    command: ["/opt/agvd/bin/agv-vehicle", "--site", "/opt/agvd/docker/compose/site.json", "--vehicle", "agv-2",
              "--broker", "tcp://mqtt:1883", "--manufacturer", "agvd", "--serial", "agv-2",
              "--map-id", "site-vda5050"]
    depends_on:
      world:
        condition: service_healthy
      mqtt:
        condition: service_healthy
    healthcheck:
      disable: true
    restart: unless-stopped

  agvd-vda:
    image: agvd:latest
    profiles: ["vda5050"]
    command: ["/opt/agvd/bin/agvd", "--config", "/opt/agvd/docker/compose/site-vda5050.json", "--broker", "tcp://mqtt:1883",
              "--bind", "0.0.0.0", "--port", "8081", "--data-dir", "/var/lib/agvd", "--web-root", "/opt/agvd/web",
              "--log-format", "json"]
    depends_on:
      mqtt:
        condition: service_healthy
    ports: ["8081:8081"]
    environment:
      AGV_ADMIN_KEY: ${AGV_ADMIN_KEY:-}
    volumes:
      - agvd-vda-data:/var/lib/agvd
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8081/healthz"]
      interval: 10s
      timeout: 3s
      retries: 3
    restart: unless-stopped

volumes:
  agvd-data:
  agvd-vda-data:
