"""Object-storage servers the suite starts on 127.0.0.1: Azurite (npm) and moto's S3 server (PyPI).

Imported as a package (``from tests.storage.servers import Azurite, MotoS3``); the session
fixtures ``azurite`` and ``moto_s3`` live in ``tests/storage/conftest.py``.
"""
