# throng's image: the four binaries on a slim runtime. Build from the repository's root:
#   docker build -f deploy/Dockerfile -t throng:0.1.0 .
# Every process of a run on one host shares /dev/shm and /tmp/iceoryx2: run one container per
# host (a pod), with a /dev/shm of at least 256 MiB (deploy/k8s/ mounts a memory volume).

FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
# The locked dependencies, release profile; the binaries are the only thing kept.
RUN cargo build --release --workspace --locked \
    && mkdir -p /out \
    && cp target/release/actor target/release/learner target/release/replay-server \
          target/release/supervisor /out/

FROM debian:bookworm-slim
RUN useradd --system --uid 10001 --home-dir /runs throng \
    && mkdir -p /runs && chown throng /runs
COPY --from=build /out/ /opt/throng/bin/
ENV PATH=/opt/throng/bin:$PATH
USER throng
WORKDIR /runs
# The supervisor finds the other binaries beside itself.
ENTRYPOINT ["supervisor"]
CMD ["--help"]
