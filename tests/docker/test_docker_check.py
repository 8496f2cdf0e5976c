"""The Docker image's recipe and its check, without Docker: what the Dockerfile promises (CPU torch pinned
as the README pins it, nothing but the package copied in, the non-root user, ``ENTRYPOINT ["prsa"]``), the
image scanner of ``scripts/docker-check.sh`` on tars made here, and the script's plain failure where no
engine can be used. The build and the runs themselves are ``bash scripts/docker-check.sh`` (``.ci/run``)."""

from __future__ import annotations

import io
import os
import re
import subprocess
import sys
import tarfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
DOCKERFILE = (REPO / "Dockerfile").read_text()
SCRIPT = REPO / "scripts" / "docker-check.sh"

PEM_A = b"-----BEGIN CERTIFICATE-----\nQUFBQUFBQUFB\nQkJCQkJC\n-----END CERTIFICATE-----\n"
PEM_B = b"-----BEGIN CERTIFICATE-----\nWFhYWFhYWFhY\n-----END CERTIFICATE-----\n"


def _instructions() -> list[str]:
    """The Dockerfile's instructions, continuation lines joined, comments dropped."""
    text = re.sub(r"\\\n", " ", DOCKERFILE)
    return [line.strip() for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]


def test_torch_is_the_readmes_cpu_pin_and_the_scripts() -> None:
    readme_pin = re.search(r"pip install torch==([0-9.]+)", (REPO / "README.md").read_text())
    assert readme_pin is not None
    assert f"ARG TORCH_VERSION={readme_pin.group(1)}" in _instructions()
    assert f"TORCH_VERSION={readme_pin.group(1)}\n" in SCRIPT.read_text()
    runs = [i for i in _instructions() if i.startswith("RUN") and "pip install" in i and "torch==" in i]
    # One install per source: the CPU index, or the +cpu wheel from the bind-mounted folder.
    assert len(runs) == 2
    assert "--index-url https://download.pytorch.org/whl/cpu" in runs[0]
    assert "--mount=type=bind,from=wheels,target=/wheels" in runs[1] and "+cpu" in runs[1]


def test_only_the_package_and_the_specs_are_copied_and_the_ca_is_a_secret() -> None:
    copied = [i.split()[1:-1] for i in _instructions() if i.split()[0] in ("COPY", "ADD")]
    assert copied == [["pyproject.toml"], ["README.md"], ["prsa_cli"], ["experiments.toml"]]
    for run in (i for i in _instructions() if i.startswith("RUN") and "pip-ca" in i):
        assert "--mount=type=secret,id=pip-ca" in run
    ignored = (REPO / ".dockerignore").read_text().split()
    for path in (".git", ".venv", "runs", "**/__pycache__"):
        assert path in ignored


def test_the_image_runs_as_uid_1000_with_prsa_as_entrypoint() -> None:
    final = _instructions()[[i.startswith("FROM torch-") for i in _instructions()].index(True) :]
    user = final.index("USER prsa")
    assert "useradd --create-home --uid 1000" in " ".join(final[:user])
    assert not any(i.startswith("USER") for i in final[user + 1 :])
    assert final[-2:] == ['ENTRYPOINT ["prsa"]', 'CMD ["--help"]']


def test_ci_runs_the_check_after_the_readmes_test_command() -> None:
    lines = [line.strip() for line in (REPO / ".ci" / "run").read_text().splitlines()]
    assert lines.index("bash scripts/docker-check.sh") > lines.index("python -m pytest -q")


def _scanner(tmp_path: Path) -> Path:
    """The Python scanner the script writes out, taken from the script's here-document."""
    found = re.search(r"<<'PY'\n(.*?)\nPY\n", SCRIPT.read_text(), re.S)
    assert found is not None
    path = tmp_path / "scan_image.py"
    path.write_text(found.group(1))
    return path


def _tar(files: dict[str, bytes], dirs: tuple[str, ...] = ()) -> bytes:
    out = io.BytesIO()
    with tarfile.open(fileobj=out, mode="w") as tar:
        for name in dirs:
            info = tarfile.TarInfo(name)
            info.type = tarfile.DIRTYPE
            tar.addfile(info)
        for name, data in files.items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    return out.getvalue()


def _scan(tmp_path: Path, image: bytes) -> subprocess.CompletedProcess[str]:
    host = tmp_path / "host"
    (host / "usr/local/share/ca-certificates").mkdir(parents=True)
    bundle = host / "bundle.crt"
    bundle.write_bytes(PEM_B + PEM_A)
    added = host / "usr/local/share/ca-certificates/added.crt"
    added.write_bytes(PEM_A)
    # The scanner knows a certificate added to the host's store by its folder, as update-ca-certificates does.
    result = subprocess.run(
        [sys.executable, str(_scanner(tmp_path)), str(bundle), str(added)],
        input=image,
        capture_output=True,
        timeout=60,
        check=False,
    )
    return subprocess.CompletedProcess(
        result.args, result.returncode, result.stdout.decode(), result.stderr.decode()
    )


def test_the_scanner_passes_an_image_with_its_own_certificates(tmp_path: Path) -> None:
    clean = _tar(
        {"etc/ssl/certs/ca-certificates.crt": PEM_B, "opt/venv/certifi/cacert.pem": PEM_B * 3},
        dirs=("tmp", "app/runs", "home/prsa"),
    )
    result = _scan(tmp_path, clean)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "scanned 2 files" in result.stdout and "2 with PEM certificates" in result.stdout
    assert result.stdout.rstrip().endswith("0 findings")


def test_the_scanner_finds_the_hosts_bundle_an_added_certificate_and_caches(tmp_path: Path) -> None:
    leaky = _tar(
        {
            "usr/share/leak/bundle.pem": PEM_B + PEM_A,  # the host's bundle, byte for byte
            "opt/venv/certifi/cacert.pem": PEM_B + PEM_A.replace(b"\n", b"\r\n"),  # the added one, inside
            "root/.cache/pip/http/x": b"cached",
            "home/prsa/.cache/torch/hub/y": b"cached",
            "app/runs/mlflow.db": b"a run",
            "var/cache/apt/archives/python3_3.11.deb": b"deb",
        }
    )
    result = _scan(tmp_path, leaky)
    assert result.returncode == 1
    out = result.stdout
    assert f"/usr/share/leak/bundle.pem is the host's {tmp_path}/host/bundle.crt (same sha256)" in out
    assert "/opt/venv/certifi/cacert.pem holds the host's" in out and "added.crt" in out
    for name in ("root/.cache", "home/prsa/.cache", "app/runs/mlflow.db", "python3_3.11.deb"):
        leftovers = [line for line in out.splitlines() if "cache, credential or leftover" in line]
        assert any(name in line for line in leftovers), name


def test_without_an_engine_the_script_says_so_and_fails(tmp_path: Path) -> None:
    """As a user who is not root, with no engine reachable: no install, no start, a plain non-zero exit."""
    stubs = tmp_path / "bin"
    stubs.mkdir()
    fake_id = stubs / "id"
    fake_id.write_text(
        '#!/bin/sh\ncase "$1" in -u|-g) echo 4321 ;; -un) echo someone ;; *) exec /usr/bin/id "$@" ;; esac\n'
    )
    fake_id.chmod(0o755)
    env = {
        **os.environ,
        "PATH": f"{stubs}:{os.environ['PATH']}",
        "DOCKER_HOST": f"unix://{tmp_path}/no-engine.sock",
        "TMPDIR": str(tmp_path),
    }
    result = subprocess.run(
        ["bash", str(SCRIPT)], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120, check=False
    )
    out = result.stdout + result.stderr
    assert result.returncode == 1, out
    assert "docker-check: no Docker engine can be used here, so the image cannot be built or run" in out
    assert re.search(r"^engine +exit +1 .* FAILED$", out, re.M), out
    assert out.rstrip().endswith("docker-check: 0 passed, 1 failed")
    assert "installing docker.io" not in out and "engine started by this script" not in out
