# Builds cas-server and serves the archives mounted at /models.
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p cas-server

FROM debian:bookworm-slim
RUN useradd --system --no-create-home cas
COPY --from=build /src/target/release/cas-server /usr/local/bin/cas-server
USER cas
EXPOSE 7878 8080
VOLUME ["/models"]
ENTRYPOINT ["/bin/sh", "-c", "exec cas-server serve /models/*.cas --tcp 0.0.0.0:7878 --http 0.0.0.0:8080"]
