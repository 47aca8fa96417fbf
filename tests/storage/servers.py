"""Azurite (Microsoft's Azure Storage emulator, from npm into ``.tools/``) and moto's S3 server.

Each server runs as a child process on a free port of 127.0.0.1 with its data in a temporary
folder; :meth:`stop` and :meth:`start` stop and restart it on the same port and data (the
outage tests). :attr:`env` is the store's standard environment a client needs.
"""

from __future__ import annotations

import datetime as dt
import os
import shutil
import signal
import subprocess
from pathlib import Path

from tests.stac.ports import ServerError, _wait_port, free_port

ROOT = Path(__file__).resolve().parents[2]
AZURITE = ROOT / ".tools" / "node_modules" / ".bin" / "azurite-blob"

#: Azurite's well-known development account (public, documented by Microsoft)
DEV_ACCOUNT = "devstoreaccount1"
DEV_KEY = "Eby8vdM02xNOcqFlqUwJPLlmEtlCDXJ1OUzFT50uSRZ6IFsuFq2UVErCz4I6tq/K1SZFPTOtr/KBHBeksoGMGw=="


class _Server:
    """A child process serving on ``port`` (restartable)."""

    what = "server"

    def __init__(self, data: Path):
        self.data = Path(data)
        self.port = free_port()
        self.proc: subprocess.Popen | None = None

    def command(self) -> list[str]:
        raise NotImplementedError

    def start(self, timeout: float = 60.0) -> None:
        """Start (or restart) the server and wait until it listens."""
        log = open(self.data / f"{self.what}.log", "ab")  # noqa: SIM115 (the child keeps it)
        self.proc = subprocess.Popen(
            self.command(), stdout=log, stderr=subprocess.STDOUT, start_new_session=True
        )
        _wait_port(self.port, timeout, self.proc, self.what)

    def stop(self) -> None:
        """Stop the server (its data folder stays, for :meth:`start`)."""
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(10)
        self.proc = None


class Azurite(_Server):
    """Azurite's blob service with the development account, through ``adlfs``."""

    what = "azurite"

    @staticmethod
    def available() -> str | None:
        """Why Azurite cannot run here (``None``: it can)."""
        if not AZURITE.exists():
            return f"{AZURITE} is missing: scripts/setup.sh installs Azurite with npm"
        if shutil.which("node") is None:
            return "node is not installed (apt-get install nodejs npm)"
        return None

    def command(self) -> list[str]:
        return [
            str(AZURITE),
            "--blobHost",
            "127.0.0.1",
            "--blobPort",
            str(self.port),
            "--location",
            str(self.data),
            "--skipApiVersionCheck",
            "--loose",
            "--silent",
            "--disableTelemetry",
        ]

    @property
    def endpoint(self) -> str:
        return f"http://127.0.0.1:{self.port}/{DEV_ACCOUNT}"

    @property
    def connection_string(self) -> str:
        return (
            f"DefaultEndpointsProtocol=http;AccountName={DEV_ACCOUNT};AccountKey={DEV_KEY};"
            f"BlobEndpoint={self.endpoint};"
        )

    @property
    def env(self) -> dict[str, str]:
        return {"AZURE_STORAGE_CONNECTION_STRING": self.connection_string}

    def client(self):  # noqa: ANN201 (azure.storage.blob.BlobServiceClient)
        from azure.storage.blob import BlobServiceClient

        return BlobServiceClient.from_connection_string(self.connection_string)

    def create_container(self, name: str) -> None:
        from azure.core.exceptions import ResourceExistsError

        try:
            self.client().create_container(name)
        except ResourceExistsError:
            pass

    def sas_env(self, container: str, expiry: dt.datetime) -> dict[str, str]:
        """A connection string with a container SAS token expiring at ``expiry`` (no key)."""
        from azure.storage.blob import ContainerSasPermissions, generate_container_sas

        sas = generate_container_sas(
            DEV_ACCOUNT,
            container,
            account_key=DEV_KEY,
            permission=ContainerSasPermissions(read=True, write=True, list=True, delete=True),
            expiry=expiry,
        )
        return {
            "AZURE_STORAGE_CONNECTION_STRING": (
                f"BlobEndpoint={self.endpoint};SharedAccessSignature={sas}"
            )
        }


class MotoS3(_Server):
    """moto's S3 API server (``moto_server`` from ``moto[server]``), through ``s3fs``."""

    what = "moto"

    @staticmethod
    def available() -> str | None:
        if shutil.which("moto_server", path=str(ROOT / ".venv" / "bin")) is None:
            return "moto_server is missing: pip install 'moto[server]' (requirements.txt)"
        return None

    def command(self) -> list[str]:
        return [
            str(ROOT / ".venv" / "bin" / "moto_server"),
            "-H",
            "127.0.0.1",
            "-p",
            str(self.port),
        ]

    @property
    def env(self) -> dict[str, str]:
        return {
            "AWS_ACCESS_KEY_ID": "testing",
            "AWS_SECRET_ACCESS_KEY": "testing",
            "AWS_ENDPOINT_URL": f"http://127.0.0.1:{self.port}",
            "AWS_DEFAULT_REGION": "us-east-1",
        }

    def create_bucket(self, name: str) -> None:
        import boto3

        env = self.env
        boto3.client(
            "s3",
            endpoint_url=env["AWS_ENDPOINT_URL"],
            aws_access_key_id="testing",
            aws_secret_access_key="testing",
            region_name="us-east-1",
        ).create_bucket(Bucket=name)


def started(server: _Server) -> _Server:
    """``server`` started, or a :class:`ServerError` saying why it cannot be."""
    why = server.available()  # type: ignore[attr-defined]
    if why:
        raise ServerError(why)
    server.start()
    return server
