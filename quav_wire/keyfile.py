"""Read a MAVLink signing key file (the I/O next to quav_wire/signing.py, which has none).

The format is quav_wire/signing.py:key_from_text's: 64 hex digits, or a passphrase (key = its sha256, as
MAVProxy's `signing key`). Errors name the file, never its content.
"""
from __future__ import annotations

from .signing import SigningKeyError, key_from_text


class KeyFileError(Exception):
    """The key file cannot be read or holds no key."""


def read_key_file(path: str) -> bytes:
    """The 32-byte key in the file at `path`."""
    try:
        with open(path, encoding="ascii", errors="strict") as f:
            text = f.read(4096)
    except (OSError, UnicodeDecodeError) as exc:
        raise KeyFileError(f"cannot read the signing key file {path}: "
                           f"{getattr(exc, 'strerror', None) or 'not an ASCII text file'}") from None
    try:
        return key_from_text(text)
    except SigningKeyError as exc:
        raise KeyFileError(f"{path}: {exc}") from None
