# agvd and its tools on Debian 12, built with the same Debian packages as scripts/bootstrap.sh,
# in a small runtime image: a non-root user, the data directory a volume, a health check.
#   docker build -f docker/Dockerfile -t agvd .        (from the repository's top)
# docker/compose.yaml runs the simulated world, agvd and a WMS load generator from this image, and
# (profile vda5050) Mosquitto, agv-vehicle per vehicle and agvd as their VDA 5050 master.

FROM debian:bookworm AS build
COPY scripts/bootstrap.sh /src/scripts/bootstrap.sh
RUN /src/scripts/bootstrap.sh --build-only
COPY . /src
RUN cmake -S /src -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DAGV_WARNINGS_AS_ERRORS=ON \
          -DAGV_BUILD_TESTS=OFF -DAGV_ENABLE_CCACHE=OFF \
 && cmake --build /build --target agvd agv-sim agv-devtool agv-vehicle \
 && strip /build/bin/agvd /build/bin/agv-sim /build/bin/agv-devtool /build/bin/agv-vehicle

FROM debian:bookworm-slim
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      libmodbus5 libsqlite3-0 libssl3 zlib1g libmosquitto1 mosquitto python3-minimal curl \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --user-group --home-dir /var/lib/agvd --shell /usr/sbin/nologin agv \
 && mkdir -p /var/lib/agvd && chown agv:agv /var/lib/agvd
COPY --from=build /build/bin/agvd /build/bin/agv-sim /build/bin/agv-devtool /build/bin/agv-vehicle /opt/agvd/bin/
COPY web /opt/agvd/web
COPY docker/scenarios /opt/agvd/docker/scenarios
COPY docker/compose /opt/agvd/docker/compose
COPY scripts/agv-wms.py /opt/agvd/scripts/agv-wms.py
ENV PATH=/opt/agvd/bin:$PATH
USER agv
WORKDIR /var/lib/agvd
VOLUME /var/lib/agvd
EXPOSE 8080
HEALTHCHECK --interval=10s --timeout=3s --start-period=20s --retries=3 \
  CMD curl -fsS http://127.0.0.1:8080/healthz || exit 1
# By default the whole site simulated in one process (compose runs the world apart).
CMD ["/opt/agvd/bin/agvd", "--sim", "--bind", "0.0.0.0", "--port", "8080", "--data-dir", "/var/lib/agvd", \
     "--web-root", "/opt/agvd/web", "--site", "/opt/agvd/docker/scenarios/warehouse.json"]
