# kuramoto-v2x: one image for every role, chosen by the command:
#   docker run kv2x router --listen tcp/0.0.0.0:7447 --insecure      # dev: plain TCP, no ACL
#   docker run -v $PWD/pki:/pki kv2x router --config /pki/router.json5   # mTLS + ACL
#   docker run -e KV2X_VEHICLE=0 -e KV2X_CONNECT=tcp/router:7447 kv2x agent   # or flags:
#   docker run kv2x agent --vehicle 0 --connect tcp/router:7447
#   docker run kv2x plant --connect tcp/router:7447 --vehicles 12
#   docker run kv2x spat --connect tcp/router:7447
# Build from the repository root:  docker build -f deploy/Dockerfile -t kv2x:latest .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

RUN groupadd --system --gid 10001 kv2x \
    && useradd --system --uid 10001 --gid kv2x --create-home --home-dir /home/kv2x kv2x \
    && mkdir -p /data /pki \
    && chown kv2x:kv2x /data

WORKDIR /opt/kv2x
# Only what the package needs (keeps .venv, tests and outputs out of the image).
COPY pyproject.toml README.md ./
COPY agent ./agent
COPY infrastructure ./infrastructure
COPY simulator_bridge ./simulator_bridge
COPY kv2x ./kv2x
# extras: sim (kernels, plots), roadside (kv2x pki, compose), etsi (SPATEM/MAPEM)
RUN pip install ".[sim,roadside,etsi]" && kv2x --help > /dev/null

USER kv2x
WORKDIR /home/kv2x
EXPOSE 7447
ENTRYPOINT ["kv2x"]
# The default is the development router (plain TCP, no ACL: explicit --insecure, logged).
CMD ["router", "--listen", "tcp/0.0.0.0:7447", "--insecure"]
