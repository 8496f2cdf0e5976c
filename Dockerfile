# prsa in a container: CPU-only torch, the project installed, a non-root user.
#
#   docker build --build-arg PRSA_GIT_COMMIT=$(git rev-parse HEAD) -t prsa .
#   docker run --rm -v "$PWD/runs:/app/runs" prsa train experiments.toml --exp quickstart
#   docker run --rm -v "$PWD/runs:/app/runs" prsa eval --exp quickstart
#   docker run --rm -v "$PWD/runs:/app/runs" prsa table quickstart
#   # the MLflow UI, published on the host's loopback only (see docs/docker.md):
#   docker run --rm -p 127.0.0.1:5000:5000 -v "$PWD/runs:/app/runs" --entrypoint mlflow prsa \
#       ui --backend-store-uri sqlite:////app/runs/mlflow.db --host 0.0.0.0 --port 5000
#
# The image was checked by inspection only: Docker does not run on the machine it was written on.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

# The CPU build of torch first: an unpinned torch from PyPI pulls a multi-GB CUDA build.
RUN pip install torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu

WORKDIR /app
COPY pyproject.toml README.md ./
COPY prsa_cli ./prsa_cli
RUN pip install ".[onnx]" && rm -rf build prsa.egg-info
COPY experiments.toml ./

# Runs are logged with the commit they came from; there is no .git in the image.
ARG PRSA_GIT_COMMIT=unknown
ENV PRSA_GIT_COMMIT=${PRSA_GIT_COMMIT}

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
