# prsa in a container: CPU-only torch, the project installed, a non-root user (docs/docker.md).
#
#   DOCKER_BUILDKIT=1 docker build --build-arg PRSA_GIT_COMMIT=$(git rev-parse HEAD) \
#       --build-arg PRSA_GIT_DIRTY=$(test -z "$(git status --porcelain)" && echo false || echo true) -t prsa .
#   docker run --rm -v "$PWD/runs:/app/runs" prsa train experiments.toml --exp quickstart
#   docker run --rm -v "$PWD/runs:/app/runs" prsa eval --exp quickstart
#   docker run --rm -v "$PWD/runs:/app/runs" prsa table quickstart
#   # the MLflow UI, published on the host's loopback only:
#   docker run --rm -p 127.0.0.1:5000:5000 -v "$PWD/runs:/app/runs" --entrypoint mlflow prsa \
#       ui --backend-store-uri sqlite:////app/runs/mlflow.db --host 0.0.0.0 --port 5000
#
# Without Docker Hub or the PyTorch index (scripts/docker-check.sh does this), three build args and two
# BuildKit inputs swap in what the machine has; nothing of them is copied into the image:
#   --build-arg BASE=prsa-base:bookworm          a Debian bookworm made by debootstrap + docker import
#   --build-arg TORCH_FROM=wheels --build-arg TORCH_WHEELS=IMAGE
#                                                an image holding the torch wheel, bind-mounted at /wheels
#   --secret id=pip-ca,src=CA_BUNDLE             the CA bundle pip needs to reach PyPI, for the RUN only
# No `# syntax=` line: the builder's own Dockerfile frontend is used, so no frontend image is pulled.

# The base: python:3.11-slim, or any Debian bookworm (its python3.11 then comes from Debian's packages).
ARG BASE=python:3.11-slim
# Where the CPU torch wheel comes from: "index" (the PyTorch CPU index) or "wheels" (TORCH_WHEELS).
ARG TORCH_FROM=index
ARG TORCH_WHEELS=scratch
ARG TORCH_VERSION=2.13.0

FROM ${TORCH_WHEELS} AS wheels

FROM ${BASE} AS base
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PATH=/opt/venv/bin:$PATH
# Debian's python3 is externally managed (PEP 668), so prsa lives in a venv on either base.
RUN if ! command -v python3 >/dev/null; then \
        apt-get update \
        && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends python3 python3-venv \
        && rm -rf /var/lib/apt/lists/* /var/cache/apt/archives/*.deb; \
    fi \
    && python3 -m venv /opt/venv

# The CPU build of torch first: an unpinned torch from PyPI pulls a multi-GB CUDA build.
FROM base AS torch-index
ARG TORCH_VERSION
RUN --mount=type=secret,id=pip-ca \
    if [ -f /run/secrets/pip-ca ]; then export PIP_CERT=/run/secrets/pip-ca; fi \
    && pip install "torch==${TORCH_VERSION}" --index-url https://download.pytorch.org/whl/cpu

FROM base AS torch-wheels
ARG TORCH_VERSION
RUN --mount=type=bind,from=wheels,target=/wheels --mount=type=secret,id=pip-ca \
    if [ -f /run/secrets/pip-ca ]; then export PIP_CERT=/run/secrets/pip-ca; fi \
    && pip install --find-links /wheels "torch==${TORCH_VERSION}+cpu"

FROM torch-${TORCH_FROM} AS final
WORKDIR /app
# The dependencies in their own layer, so that a change to the code or the README does not reinstall them.
COPY pyproject.toml ./
RUN --mount=type=secret,id=pip-ca \
    if [ -f /run/secrets/pip-ca ]; then export PIP_CERT=/run/secrets/pip-ca; fi \
    && python3 -c "import tomllib; d = tomllib.load(open('pyproject.toml', 'rb'))['project']; \
print('\n'.join(d['dependencies'] + d['optional-dependencies']['onnx']))" > /tmp/requirements.txt \
    && pip install -r /tmp/requirements.txt && rm /tmp/requirements.txt
COPY README.md ./
COPY prsa_cli ./prsa_cli
RUN --mount=type=secret,id=pip-ca \
    if [ -f /run/secrets/pip-ca ]; then export PIP_CERT=/run/secrets/pip-ca; fi \
    && pip install --no-deps . && rm -rf build prsa.egg-info
COPY experiments.toml ./

# Runs are logged with the commit they came from and whether the tree was dirty; there is no .git
# in the image (PRSA_GIT_DIRTY: true or false; anything else is recorded as unknown).
ARG PRSA_GIT_COMMIT=unknown
ARG PRSA_GIT_DIRTY=unknown
ENV PRSA_GIT_COMMIT=${PRSA_GIT_COMMIT} PRSA_GIT_DIRTY=${PRSA_GIT_DIRTY}

RUN useradd --create-home --uid 1000 --shell /usr/sbin/nologin prsa \
    && mkdir -p /app/runs \
    && chown prsa:prsa /app/runs
USER prsa

# The embedded MLflow store (runs/mlflow.db), its artifacts and the local checkpoints live in
# /app/runs: mount a volume there to keep them. Caches go to /tmp (site-packages is read-only).
ENV PRSA_RUNS_DIR=/app/runs \
    MPLCONFIGDIR=/tmp/matplotlib \
    NUMBA_CACHE_DIR=/tmp/numba-cache
VOLUME ["/app/runs"]

# The MLflow UI / tracking server port (only used when `mlflow ui` or `mlflow server` is run).
EXPOSE 5000

ENTRYPOINT ["prsa"]
CMD ["--help"]
