#!/usr/bin/env bash
# Build the Docker image and use it as a user would (docs/docker.md): train, evaluate, tabulate, evaluate a
# shipped policy and serve the MLflow UI, with runs/ mounted from a host folder; then check what reached
# the host and what the image holds. Run by .ci/run after the tests.
#
#   bash scripts/docker-check.sh        (as root, or as a user who may use the engine)
#
# What it does where things are missing:
#   - no engine answering: installs Debian's docker.io (as root) and starts dockerd, stopped again at exit;
#   - python:3.11-slim cannot be pulled: makes a Debian bookworm base with debootstrap (prsa-base:bookworm);
#   - the PyTorch CPU index cannot be reached: the CPU wheel from pip's find-links folder, given to the
#     build as an image bind-mounted at /wheels (prsa-wheels:<sha256 of the wheel>);
#   - pip has a CA bundle configured (its `cert` setting): given to the build as the secret pip-ca.
# No engine, no BuildKit or a failed build ends it with a plain message and a non-zero exit; every later
# step runs, prints its exit code and time, and counts in the closing "N passed, N failed" line.
#
# Settings (environment): PRSA_IMAGE (default prsa:check), PRSA_BASE_IMAGE (python:3.11-slim),
# PRSA_LOCAL_BASE (prsa-base:bookworm), PRSA_WHEELS_DIR (pip's find-links), PRSA_PIP_CA (pip's cert).
# shellcheck disable=SC2317  # the steps are functions called through step(), which shellcheck cannot see
set -uo pipefail

REPO="$(cd "$(dirname "$0")/.." && pwd)"
cd "$REPO" || exit 1
IMAGE="${PRSA_IMAGE:-prsa:check}"
BASE_IMAGE="${PRSA_BASE_IMAGE:-python:3.11-slim}"
LOCAL_BASE="${PRSA_LOCAL_BASE:-prsa-base:bookworm}"
TORCH_VERSION=2.13.0
TORCH_INDEX=https://download.pytorch.org/whl/cpu
STEP_LIMIT_S=900          # [s] per container run; the quickstart training takes about a minute
WORK="$(mktemp -d "${TMPDIR:-/tmp}/prsa-docker-check.XXXXXX")"
HOST_RUNS="$WORK/runs"    # the host folder mounted at /app/runs
T_START=$(date +%s.%N)
PASSED=0
FAILED=0
SUMMARY=()
STARTED_DOCKERD_PID=""
STARTED_SYSTEMD=0
UI_NAME="prsa-check-ui-$$"

say() { printf '%s\n' "$*"; }
elapsed() { awk -v a="$1" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }'; }

# record NAME RC SECONDS: print and count one step's result.
record() {
    local verdict=passed
    if [[ "$2" -eq 0 ]]; then PASSED=$((PASSED + 1)); else FAILED=$((FAILED + 1)); verdict=FAILED; fi
    SUMMARY+=("$(printf '%-52s exit %3s  %7s s  %s' "$1" "$2" "$3" "$verdict")")
    say "-- $1: exit $2, $3 s, $verdict"
}

# step NAME CMD...: run CMD with its output shown, then record it.
step() {
    local name="$1" t0 rc
    shift
    say ""
    say "== $name"
    say "\$ $*"
    t0=$(date +%s.%N)
    "$@"
    rc=$?
    record "$name" "$rc" "$(elapsed "$t0")"
    return "$rc"
}

stop_engine() {
    if [[ -n "$STARTED_DOCKERD_PID" ]]; then
        say "stopping the engine this script started (dockerd pid $STARTED_DOCKERD_PID)"
        kill "$STARTED_DOCKERD_PID" 2>/dev/null
        for _ in $(seq 60); do kill -0 "$STARTED_DOCKERD_PID" 2>/dev/null || break; sleep 0.5; done
    elif [[ "$STARTED_SYSTEMD" -eq 1 ]]; then
        say "stopping the engine this script started (systemctl stop docker)"
        systemctl stop docker docker.socket
    fi
}

finish() {
    local rc=$1
    [[ -n "${DOCKER:-}" ]] && "$DOCKER" rm -f "$UI_NAME" >/dev/null 2>&1
    say ""
    say "== summary"
    printf '%s\n' "${SUMMARY[@]}"
    say "total wall time: $(elapsed "$T_START") s"
    stop_engine
    if [[ "$rc" -eq 0 && "$FAILED" -eq 0 ]]; then
        rm -rf "$WORK"
    else
        say "kept for inspection: $WORK"
    fi
    say "docker-check: $PASSED passed, $FAILED failed"
    [[ "$rc" -ne 0 ]] && exit "$rc"
    [[ "$FAILED" -ne 0 ]] && exit 1
    exit 0
}

# fatal MESSAGE: a step nothing later can do without.
fatal() {
    say "docker-check: $*"
    finish 1
}

apt_install() {
    if [[ "$(id -u)" -ne 0 ]] || ! command -v apt-get >/dev/null; then
        return 1
    fi
    say "installing $* from Debian's packages"
    apt-get update -q >"$WORK/apt-update.log" 2>&1 || { tail -5 "$WORK/apt-update.log"; return 1; }
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q "$@" >"$WORK/apt-install.log" 2>&1 \
        || { tail -20 "$WORK/apt-install.log"; return 1; }
}

# pip_setting KEY: pip's value for KEY (cert, find-links), the environment's first, as pip itself reads it.
pip_setting() {
    local py
    for py in "$REPO/.venv/bin/python" python3; do
        if "$py" -m pip --version >/dev/null 2>&1; then
            "$py" -m pip config list 2>/dev/null | sed -n "s/^[^.]*\.$1='\(.*\)'\$/\1/p" | head -1
            return 0
        fi
    done
}

# ---------------------------------------------------------------------------------------------------
# The engine and a client with BuildKit (RUN --mount and --secret need it).

pick_client() {
    local c major
    for c in docker /usr/bin/docker; do
        command -v "$c" >/dev/null || continue
        if "$c" buildx version >/dev/null 2>&1; then DOCKER="$(command -v "$c")"; return 0; fi
        major="$("$c" version --format '{{.Client.Version}}' 2>/dev/null | cut -d. -f1)"
        # Clients before 23 have BuildKit built in (DOCKER_BUILDKIT=1); later ones need the buildx plugin.
        if [[ "$major" =~ ^[0-9]+$ && "$major" -lt 23 ]]; then DOCKER="$(command -v "$c")"; return 0; fi
    done
    return 1
}

start_engine() {
    if ! command -v dockerd >/dev/null; then
        apt_install docker.io || return 1
    fi
    pick_client || apt_install docker.io || return 1
    pick_client || return 1
    if "$DOCKER" info >/dev/null 2>&1; then return 0; fi
    if [[ -S /var/run/docker.sock ]] && "$DOCKER" info 2>&1 | grep -q "permission denied"; then
        say "an engine is running, but this user ($(id -un)) may not use it: join the docker group"
        return 1
    fi
    [[ "$(id -u)" -eq 0 ]] || { say "no engine is running, and only root can start one"; return 1; }
    if [[ "$(ps -p 1 -o comm= 2>/dev/null)" == systemd ]] && systemctl start docker 2>/dev/null; then
        STARTED_SYSTEMD=1
    else
        dockerd >"$WORK/dockerd.log" 2>&1 &
        STARTED_DOCKERD_PID=$!
    fi
    for _ in $(seq 60); do
        "$DOCKER" info >/dev/null 2>&1 && return 0
        sleep 0.5
    done
    say "dockerd did not answer within 30 s; its log ends:"
    tail -20 "$WORK/dockerd.log" 2>/dev/null
    return 1
}

engine() {
    if pick_client && "$DOCKER" info >/dev/null 2>&1; then
        say "an engine is running; it is left running"
    else
        start_engine || return 1
        say "engine started by this script"
    fi
    say "client $DOCKER $("$DOCKER" version --format '{{.Client.Version}}'), server" \
        "$("$DOCKER" version --format '{{.Server.Version}}'), storage $("$DOCKER" info --format '{{.Driver}}')"
}

# ---------------------------------------------------------------------------------------------------
# The base image and where torch comes from.

make_local_base() {
    if "$DOCKER" image inspect "$LOCAL_BASE" >/dev/null 2>&1; then
        say "$LOCAL_BASE is there already (made $("$DOCKER" image inspect -f '{{.Created}}' "$LOCAL_BASE")); reused"
        return 0
    fi
    command -v debootstrap >/dev/null || apt_install debootstrap || return 1
    local root="$WORK/bookworm"
    say "debootstrap --variant=minbase bookworm $root"
    debootstrap --variant=minbase bookworm "$root" http://deb.debian.org/debian >"$WORK/debootstrap.log" 2>&1 \
        || { tail -20 "$WORK/debootstrap.log"; return 1; }
    rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/*
    tar -C "$root" -c . | "$DOCKER" import - "$LOCAL_BASE" || return 1
    rm -rf "$root"
}

BUILD_ARGS=()
choose_inputs() {
    if timeout 120 "$DOCKER" pull -q "$BASE_IMAGE"; then
        BUILD_ARGS+=(--build-arg "BASE=$BASE_IMAGE")
    else
        say "$BASE_IMAGE cannot be pulled: the local Debian bookworm base instead"
        make_local_base || return 1
        BUILD_ARGS+=(--build-arg "BASE=$LOCAL_BASE")
    fi
    local ca="${PRSA_PIP_CA:-$(pip_setting cert)}"
    if [[ -n "$ca" ]]; then
        [[ -f "$ca" ]] || { say "pip's CA bundle $ca does not exist"; return 1; }
        say "pip's CA bundle $ca goes to the build as the secret pip-ca (not into the image)"
        BUILD_ARGS+=(--secret "id=pip-ca,src=$ca")
        PIP_CA="$ca"
    fi
    if curl -sSf -o /dev/null --max-time 20 ${ca:+--cacert "$ca"} "$TORCH_INDEX/torch/"; then
        say "torch $TORCH_VERSION from the PyTorch CPU index"
        BUILD_ARGS+=(--build-arg TORCH_FROM=index)
        return 0
    fi
    local dir wheel="" sha tag
    for dir in ${PRSA_WHEELS_DIR:-$(pip_setting find-links)}; do
        dir="${dir#file://}"
        for f in "$dir"/torch-"$TORCH_VERSION"+cpu-cp311-cp311-*linux*x86_64.whl; do
            [[ -f "$f" ]] && wheel="$f" && break 2
        done
    done
    [[ -n "$wheel" ]] || { say "the PyTorch CPU index cannot be reached and no torch-$TORCH_VERSION+cpu wheel" \
        "is in pip's find-links folder"; return 1; }
    sha="$(sha256sum "$wheel" | cut -c1-12)"
    tag="prsa-wheels:$sha"
    say "the PyTorch CPU index cannot be reached: $wheel, as the image $tag"
    if ! "$DOCKER" image inspect "$tag" >/dev/null 2>&1; then
        tar -C "$(dirname "$wheel")" -c "$(basename "$wheel")" | "$DOCKER" import - "$tag" || return 1
    fi
    BUILD_ARGS+=(--build-arg TORCH_FROM=wheels --build-arg "TORCH_WHEELS=$tag")
}

build() {
    local commit dirty old new
    commit="$(git -C "$REPO" rev-parse HEAD 2>/dev/null || echo unknown)"
    dirty=unknown
    if status="$(git -C "$REPO" status --porcelain 2>/dev/null)"; then
        if [ -z "$status" ]; then dirty=false; else dirty=true; fi
    fi
    old="$("$DOCKER" image inspect -f '{{.Id}}' "$IMAGE" 2>/dev/null)"
    say "DOCKER_BUILDKIT=1 $DOCKER build --progress=plain ${BUILD_ARGS[*]} --build-arg PRSA_GIT_COMMIT=$commit" \
        "--build-arg PRSA_GIT_DIRTY=$dirty -t $IMAGE ."
    DOCKER_BUILDKIT=1 "$DOCKER" build --progress=plain "${BUILD_ARGS[@]}" \
        --build-arg "PRSA_GIT_COMMIT=$commit" --build-arg "PRSA_GIT_DIRTY=$dirty" -t "$IMAGE" . >"$WORK/build.log" 2>&1
    local rc=$?
    # One line per build step: its time (or CACHED) and its first line; the whole log is kept on failure.
    awk '/^#[0-9]+ / && !($1 in name) { n = $1; sub(/^#[0-9]+ /, ""); gsub(/ +/, " "); name[n] = substr($0, 1, 110) }
         /^#[0-9]+ (DONE|CACHED|ERROR)/ && name[$1] !~ /^\[internal\]/ { printf "%-8s %s\n", $2 " " $3, name[$1] }' \
        "$WORK/build.log"
    [[ $rc -eq 0 ]] || { tail -40 "$WORK/build.log"; return "$rc"; }
    # The image this build replaced, so that repeated checks do not fill the disk (kept if still in use).
    new="$("$DOCKER" image inspect -f '{{.Id}}' "$IMAGE")"
    [[ -n "$old" && "$old" != "$new" ]] && "$DOCKER" rmi "$old" >/dev/null 2>&1
    say "image $new"
    return 0
}

# ---------------------------------------------------------------------------------------------------
# Runs with runs/ mounted from the host.

# The container never runs as root: uid 1000 (the image's user) when root invokes this, else the caller.
if [[ "$(id -u)" -eq 0 ]]; then RUN_UID=1000; RUN_GID=1000; else RUN_UID="$(id -u)"; RUN_GID="$(id -g)"; fi

in_container() {
    local name="prsa-check-$$-$RANDOM" rc
    timeout "$STEP_LIMIT_S" "$DOCKER" run --rm --name "$name" --user "$RUN_UID:$RUN_GID" \
        -v "$HOST_RUNS:/app/runs" "$IMAGE" "$@"
    rc=$?
    [[ $rc -eq 124 ]] && say "stopped after $STEP_LIMIT_S s" && "$DOCKER" rm -f "$name" >/dev/null 2>&1
    return "$rc"
}

host_folder() {
    ls -ln "$HOST_RUNS" "$HOST_RUNS/reports" || return 1
    local store="$HOST_RUNS/mlflow.db" table="$HOST_RUNS/reports/quickstart.md" others
    [[ -s "$store" ]] || { say "no MLflow store at $store"; return 1; }
    [[ -s "$table" ]] || { say "no table at $table"; return 1; }
    others="$(find "$HOST_RUNS" ! -uid "$RUN_UID" | head -5)"
    [[ -z "$others" ]] || { say "not owned by uid $RUN_UID: $others"; return 1; }
    say "$(find "$HOST_RUNS" | wc -l) entries, all owned by uid $RUN_UID ($(du -sh "$HOST_RUNS" | cut -f1))"
    head -8 "$table"
}

mlflow_ui() {
    "$DOCKER" run -d --rm --name "$UI_NAME" --user "$RUN_UID:$RUN_GID" -p 127.0.0.1::5000 \
        -v "$HOST_RUNS:/app/runs" --entrypoint mlflow "$IMAGE" \
        ui --backend-store-uri sqlite:////app/runs/mlflow.db --host 0.0.0.0 --port 5000 >/dev/null || return 1
    local published port code="" t0 addr
    published="$("$DOCKER" port "$UI_NAME" 5000/tcp)"
    say "published: $published"
    [[ "$published" =~ ^127\.0\.0\.1:[0-9]+$ ]] || { say "not published on 127.0.0.1 only"; return 1; }
    port="${published##*:}"
    t0=$(date +%s.%N)
    for _ in $(seq 180); do
        code="$(curl -s -o /dev/null -w '%{http_code}' --max-time 5 "http://127.0.0.1:$port/")"
        [[ "$code" == 200 ]] && break
        sleep 1
    done
    say "GET http://127.0.0.1:$port/ -> HTTP $code after $(elapsed "$t0") s"
    [[ "$code" == 200 ]] || { "$DOCKER" logs --tail 20 "$UI_NAME"; return 1; }
    curl -s --max-time 10 "http://127.0.0.1:$port/ajax-api/2.0/mlflow/experiments/search?max_results=50" \
        | grep -q '"name": *"quickstart"' || { say "the UI's API does not list the experiment quickstart"; return 1; }
    say "the UI's API lists the experiment quickstart"
    for addr in $(hostname -I 2>/dev/null); do
        [[ "$addr" == 127.* || "$addr" == *:* ]] && continue
        if curl -s -o /dev/null --max-time 3 "http://$addr:$port/"; then
            say "the UI answers on $addr:$port too"
            return 1
        fi
        say "http://$addr:$port/ refuses, as it should"
    done
}

# ---------------------------------------------------------------------------------------------------
# What the image holds.

inspect_image() {
    local user entry env
    user="$("$DOCKER" image inspect -f '{{.Config.User}}' "$IMAGE")"
    entry="$("$DOCKER" image inspect -f '{{json .Config.Entrypoint}}' "$IMAGE")"
    env="$("$DOCKER" image inspect -f '{{range .Config.Env}}{{println .}}{{end}}' "$IMAGE")"
    say "user $user ($("$DOCKER" run --rm --entrypoint id "$IMAGE")), entrypoint $entry"
    say "size $("$DOCKER" image inspect -f '{{.Size}}' "$IMAGE" | awk '{ printf "%.0f MB", $1 / 1e6 }')"
    [[ "$user" == prsa && "$entry" == '["prsa"]' ]] || { say "not the non-root user with ENTRYPOINT [\"prsa\"]"; return 1; }
    if grep -iE 'cert|passw|token|secret|proxy|credential' <<<"$env"; then
        say "the image's environment names a credential or a certificate"
        return 1
    fi
    # The host's CA files: the bundle given to pip (compared whole: were it byte for byte the base's own
    # bundle, this reports it all the same) and the certificates added to the host's store (also searched
    # for, one by one, in every file of the image that holds PEM certificates).
    local cas=() f
    [[ -n "${PIP_CA:-}" ]] && cas+=("$PIP_CA")
    for f in /usr/local/share/ca-certificates/*; do [[ -f "$f" ]] && cas+=("$f"); done
    cat >"$WORK/scan_image.py" <<'PY'
"""Scan `docker export` (a tar on stdin) for the host's CA files, caches and credentials."""

import hashlib
import re
import sys
import tarfile

PEM = re.compile(rb"-----BEGIN CERTIFICATE-----(.*?)-----END CERTIFICATE-----", re.S)
hosts = {}  # (size, sha256) -> host path
added = {}  # base64 body of a certificate added to the host's store -> host path
for path in sys.argv[1:]:
    data = open(path, "rb").read()
    hosts[(len(data), hashlib.sha256(data).hexdigest())] = path
    if "/usr/local/share/ca-certificates/" in path:
        for body in PEM.findall(data):
            added[b"".join(body.split())] = path
sizes = {size for size, _ in hosts}
CACHES = re.compile(
    r"(^|/)(\.cache|pip-ephem-wheel-cache[^/]*|pip-req-build[^/]*|pip-build-env[^/]*|torchinductor[^/]*|"
    r"\.netrc|\.pypirc|\.git-credentials|pip\.conf|\.docker)(/|$)"
    r"|^(tmp|wheels|run/secrets|app/runs)/.+|^var/cache/apt/archives/.+\.deb$|^var/lib/apt/lists/[^/]+_"
)
found, files, nbytes, pems = [], 0, 0, 0
with tarfile.open(fileobj=sys.stdin.buffer, mode="r|") as tar:
    for member in tar:
        name = member.name.removeprefix("./").lstrip("/")
        if CACHES.search(name):
            found.append(f"cache, credential or leftover: /{name}")
        if not member.isfile():
            continue
        files += 1
        nbytes += member.size
        if member.size not in sizes and member.size > 8_000_000:
            continue
        data = tar.extractfile(member).read()
        key = (len(data), hashlib.sha256(data).hexdigest())
        if key in hosts:
            found.append(f"/{name} is the host's {hosts[key]} (same sha256)")
        if b"-----BEGIN CERTIFICATE-----" in data:
            pems += 1
            for body in PEM.findall(data):
                if b"".join(body.split()) in added:
                    found.append(f"/{name} holds the host's {added[b''.join(body.split())]}")
print(f"scanned {files} files ({nbytes / 1e6:.0f} MB), {pems} with PEM certificates, against "
      f"{len(hosts)} host CA files: {', '.join(sys.argv[1:])}")
for line in found[:40]:
    print(line)
print(f"{len(found)} findings")
sys.exit(1 if found else 0)
PY
    local cid rc
    cid="$("$DOCKER" create "$IMAGE")" || return 1
    "$DOCKER" export "$cid" | python3 "$WORK/scan_image.py" "${cas[@]}"
    rc=$?
    "$DOCKER" rm -v "$cid" >/dev/null
    return "$rc"
}

# ---------------------------------------------------------------------------------------------------

trap 'trap - INT TERM; fatal "interrupted"' INT TERM
say "docker-check: $(git -C "$REPO" rev-parse --short HEAD 2>/dev/null), $(date -u +%FT%TZ)," \
    "$(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)"
step "engine" engine || fatal "no Docker engine can be used here, so the image cannot be built or run"
step "base image and torch source" choose_inputs || fatal "no base image or no torch wheel for the build"
step "build $IMAGE" build || fatal "the image did not build"
mkdir -p "$HOST_RUNS"
[[ "$(id -u)" -eq 0 ]] && chown "$RUN_UID:$RUN_GID" "$HOST_RUNS"
say ""
say "host folder $HOST_RUNS mounted at /app/runs; the container runs as uid $RUN_UID" \
    "$([[ "$(id -u)" -eq 0 ]] && echo '(the image user: root invoked this, and the container is never root)')"
step "prsa --help" in_container --help
step "prsa train experiments.toml --exp quickstart" in_container train experiments.toml --exp quickstart
step "prsa eval --exp quickstart" in_container eval --exp quickstart
step "prsa table quickstart" in_container table quickstart
step "prsa eval --model prsa-s0 --envs train --episodes 5" in_container eval --model prsa-s0 --envs train --episodes 5
step "host folder: store and tables, owner" host_folder
step "MLflow UI on 127.0.0.1 only, HTTP 200" mlflow_ui
"$DOCKER" rm -f "$UI_NAME" >/dev/null 2>&1
step "image: user, size, no host CA, caches, credentials" inspect_image
finish 0
