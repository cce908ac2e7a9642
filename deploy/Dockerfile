# pelletdemd in a container: a multi-stage Debian 12 build (build stage with the -dev packages,
# runtime stage with the shared libraries only). Build from the repository root:
#   docker build -f deploy/Dockerfile -t pelletdem:latest .
# Run (the store on a volume; TLS and a token when it listens beyond loopback):
#   docker run -v pelletdem-store:/var/lib/pelletdem -v /etc/pelletdem:/etc/pelletdem:ro -p 50051:50051 \
#     pelletdem:latest --tls-cert /etc/pelletdem/tls.crt --tls-key /etc/pelletdem/tls.key \
#     --token-file /etc/pelletdem/token
FROM debian:12 AS build
RUN apt-get update && apt-get install -y --no-install-recommends \
      build-essential cmake ninja-build pkg-config git ca-certificates \
      libgrpc++-dev libgrpc-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler \
      libeigen3-dev libhdf5-dev libspdlog-dev libfmt-dev libgtest-dev libgmock-dev \
      libcli11-dev libbenchmark-dev \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN cmake -S . -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DPELLETDEM_NATIVE=OFF \
    && ninja -C /build server/pelletdemd client/pelletdem

FROM debian:12-slim AS runtime
# the runtime libraries of the build's -dev packages (gRPC, Protobuf, HDF5, spdlog, fmt, OpenMP)
RUN apt-get update && apt-get install -y --no-install-recommends \
      libgrpc++1.51 libprotobuf32 libhdf5-103-1 libspdlog1.10 libfmt9 libgomp1 ca-certificates \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --uid 10001 --user-group --home-dir /var/lib/pelletdem --create-home pelletdem
COPY --from=build /build/server/pelletdemd /build/client/pelletdem /usr/local/bin/
USER pelletdem
VOLUME /var/lib/pelletdem
EXPOSE 50051
# beyond loopback pelletdemd wants TLS (or --insecure, for a private network only)
ENTRYPOINT ["/usr/local/bin/pelletdemd", "--listen", "0.0.0.0:50051", "--store", "/var/lib/pelletdem/store"]
