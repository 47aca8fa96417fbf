"""Credentials of each object store, from that store's standard environment only.

Nothing is read from a URL or a configuration file of autoseg, and nothing read here is ever
logged or recorded: :func:`storage_options` returns the keyword arguments of the store's fsspec
filesystem (they hold secrets: pass them on, never print them), :func:`credential_hint` the
variables to set, for error messages.

=========  ======================================================================================
store      environment (first that is set wins)
=========  ======================================================================================
``az``     ``AZURE_STORAGE_CONNECTION_STRING``; or ``AZURE_STORAGE_ACCOUNT_NAME`` (or the account
           in an ``abfs://container@account...`` URL) with ``AZURE_STORAGE_ACCOUNT_KEY`` or
           ``AZURE_STORAGE_SAS_TOKEN``; or ``AZURE_STORAGE_ACCOUNT_NAME`` alone with Azure's
           default credential chain (managed identity, ``az login``: ``AZURE_CLIENT_ID`` ...)
``s3``     botocore's chain: ``AWS_ACCESS_KEY_ID`` / ``AWS_SECRET_ACCESS_KEY`` /
           ``AWS_SESSION_TOKEN``, ``AWS_PROFILE``, instance roles; ``AWS_ENDPOINT_URL`` (or
           ``AWS_ENDPOINT_URL_S3``) for an S3-compatible server, ``AWS_DEFAULT_REGION``
``gs``     gcsfs' defaults: ``GOOGLE_APPLICATION_CREDENTIALS``, ``gcloud`` login, metadata server
=========  ======================================================================================
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

from autoseg.errors import AutosegError
from autoseg.storage.location import Location

AZ_CONNECTION_STRING = "AZURE_STORAGE_CONNECTION_STRING"
AZ_ACCOUNT_NAME = "AZURE_STORAGE_ACCOUNT_NAME"
AZ_ACCOUNT_KEY = "AZURE_STORAGE_ACCOUNT_KEY"
AZ_SAS_TOKEN = "AZURE_STORAGE_SAS_TOKEN"
AWS_ENDPOINT = ("AWS_ENDPOINT_URL_S3", "AWS_ENDPOINT_URL")


class NoCredentialError(AutosegError, PermissionError):
    """The environment holds no credential for a store; the message names the variables."""


def credential_hint(kind: str) -> str:
    """The environment variables that give ``kind``'s store a credential (for messages)."""
    if kind == "az":
        return (
            f"set {AZ_CONNECTION_STRING}, or {AZ_ACCOUNT_NAME} with {AZ_ACCOUNT_KEY} or "
            f"{AZ_SAS_TOKEN}"
        )
    if kind == "s3":
        return "set AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY (or AWS_PROFILE; AWS_ENDPOINT_URL for a non-AWS server)"
    if kind == "gs":
        return "set GOOGLE_APPLICATION_CREDENTIALS (or run gcloud auth application-default login)"
    return "no credential is needed"


def _azure(loc: Location, env: Mapping[str, str]) -> dict[str, Any]:
    if env.get(AZ_CONNECTION_STRING):
        return {"connection_string": env[AZ_CONNECTION_STRING]}
    account = loc.account or env.get(AZ_ACCOUNT_NAME)
    if not account:
        raise NoCredentialError(
            f"{loc.url}: no Azure credential in the environment; {credential_hint('az')}"
        )
    if env.get(AZ_ACCOUNT_KEY):
        return {"account_name": account, "account_key": env[AZ_ACCOUNT_KEY]}
    if env.get(AZ_SAS_TOKEN):
        return {"account_name": account, "sas_token": env[AZ_SAS_TOKEN].lstrip("?")}
    return {"account_name": account, "anon": False}  # Azure's default credential chain


def _s3(env: Mapping[str, str]) -> dict[str, Any]:
    options: dict[str, Any] = {}
    endpoint = next((env[k] for k in AWS_ENDPOINT if env.get(k)), None)
    if endpoint:
        options["endpoint_url"] = endpoint
    if env.get("AWS_DEFAULT_REGION"):
        options["client_kwargs"] = {"region_name": env["AWS_DEFAULT_REGION"]}
    return options


def storage_options(loc: Location, environ: Mapping[str, str] | None = None) -> dict[str, Any]:
    """The fsspec keyword arguments (secrets included) of ``loc``'s store, from the environment.

    Raises:
        NoCredentialError: Azure without any of its variables (the other stores' libraries look
            further themselves: profiles, instance metadata).
    """
    env = os.environ if environ is None else environ
    if loc.kind == "az":
        return _azure(loc, env)
    if loc.kind == "s3":
        return _s3(env)
    return {}


def fingerprint_of_options(options: Mapping[str, Any]) -> tuple[tuple[str, str], ...]:
    """A hashable key of ``options`` for caching filesystems (never shown to anyone)."""
    return tuple(sorted((k, repr(v)) for k, v in options.items()))
