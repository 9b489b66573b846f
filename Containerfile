# The harvest-twin image: Debian slim with Mesa's software Vulkan driver (lavapipe) and
# the release binary, for the Kubernetes Indexed Job of docs/cluster.md or any container
# runtime. Build and push (docs/cluster.md):
#   podman build -t REGISTRY/harvest-twin:TAG -f Containerfile .
#   podman push REGISTRY/harvest-twin:TAG
# The image's working folder /work holds the shipped scenario, sweep and benchmark files,
# so `harvest-twin sweep sweeps/speed.toml ...` runs there as it does in the repository.

FROM docker.io/library/rust:1-slim-bookworm AS build
RUN apt-get update \
 && apt-get install -y --no-install-recommends pkg-config libfontconfig1-dev \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p scenarios

FROM docker.io/library/debian:bookworm-slim
RUN apt-get update \
 && apt-get install -y --no-install-recommends mesa-vulkan-drivers libvulkan1 libfontconfig1 fonts-dejavu-core \
 && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/target/release/harvest-twin /usr/local/bin/harvest-twin
WORKDIR /work
RUN chown 1000:1000 /work
COPY scenarios/*.toml scenarios/
COPY sweeps/ sweeps/
COPY benchmarks/standard.toml benchmarks/
ENV XDG_RUNTIME_DIR=/tmp
USER 1000:1000
ENTRYPOINT ["harvest-twin"]
CMD ["--help"]
