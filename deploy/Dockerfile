# An image with the lpnn binary and onnxruntime's library, for the array tasks of
# deploy/kubernetes (or any container farm). From the repository root:
#   docker build -f deploy/Dockerfile -t lpnn:latest .
FROM debian:12 AS build
RUN apt-get update -qq && apt-get install -y -qq sudo git
WORKDIR /src
COPY . .
RUN bash scripts/setup.sh && PATH="$HOME/.cargo/bin:$PATH" cargo build --release --locked -p lpnn-cli

FROM debian:12-slim
RUN apt-get update -qq && apt-get install -y -qq --no-install-recommends libvulkan1 mesa-vulkan-drivers ca-certificates && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/target/release/lpnn /usr/local/bin/lpnn
COPY --from=build /src/.tools/onnxruntime /opt/onnxruntime
ENV ORT_DYLIB_PATH=/opt/onnxruntime/libonnxruntime.so
ENTRYPOINT []
