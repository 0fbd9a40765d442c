# cas-server with the browser client and the bundled demo models (the Stanford Bunny as
# statistical and as differential points). Serves the archives mounted at /models, or the
# demo models when none are mounted; the browser page is on port 8080, TCP on 7878.
#   docker build -f deploy/Dockerfile -t cas-server .
#   docker run -p 7878:7878 -p 8080:8080 cas-server        # then open http://127.0.0.1:8080/
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
# client-web/build.sh installs the wasm32 target and the locked wasm-bindgen-cli itself.
RUN bash client-web/build.sh \
 && cargo build --release --locked -p cas-server \
 && mkdir -p /demo \
 && target/release/cas-server build data/bunny.obj -o /demo/bunny.cas \
 && target/release/cas-server build --kind differential data/bunny.obj -o /demo/bunny-dp.cas

FROM debian:bookworm-slim
RUN useradd --system --no-create-home cas
COPY --from=build /src/target/release/cas-server /usr/local/bin/cas-server
COPY --from=build /src/client-web/dist /srv/cas/web
COPY --from=build /demo /srv/cas/demo
COPY deploy/entrypoint.sh /usr/local/bin/cas-entrypoint
USER cas
EXPOSE 7878 8080
VOLUME ["/models"]
ENTRYPOINT ["/bin/sh", "/usr/local/bin/cas-entrypoint"]
