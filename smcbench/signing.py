"""Ed25519 signatures of result records: who made a record, not only that it is intact.

A record's ``digest`` is an unkeyed SHA-256, so anyone can edit a record and re-seal it.  A
maintainer's signature cannot be made without the maintainer's private key: ``sign_record`` adds

    "signature": {"key": KEY_ID, "ed25519": BASE64}

over the record's canonical JSON without its ``signature`` field (sorted keys, compact
separators, no NaN: :func:`smcbench.records.canonical`), which covers the digest too.  The
digest excludes the signature, so a signed record stays sealed, and records sealed before
signatures existed still verify.  ``verify_record`` accepts only the public keys published in
``smcbench/keys/maintainers.json`` (``trusted_keys``); the leaderboard marks a row ✓ verified
only for private-seed records signed by one of them.

The cryptography is the ``cryptography`` package's Ed25519, not ours.  Private keys are PEM
(PKCS#8, unencrypted) files of mode 0600, kept out of the repository, e.g.
``~/.config/smcbench/maintainer-ed25519.pem``; ``smcbench keygen --out PATH`` makes one.
"""
from __future__ import annotations

import base64
import binascii
import datetime as _dt
import hashlib
import os
import re
from pathlib import Path
from typing import Any, Iterable, Mapping

from cryptography.exceptions import InvalidSignature, UnsupportedAlgorithm
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from .files import read_json
from .records import RecordError, canonical

KEYS_FILE = Path(__file__).resolve().parent / "keys" / "maintainers.json"
_KEY_ID = re.compile(r"[0-9a-f]{16}")


class SigningError(RecordError):
    """A key file, key list or signature that cannot be used; one line naming the file."""


# -- keys --------------------------------------------------------------------------------------
def _raw(public_key: Ed25519PublicKey) -> bytes:
    return public_key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)


def key_id(public_key: Ed25519PublicKey) -> str:
    """The first 16 hex digits of the SHA-256 of the raw 32-byte public key."""
    return hashlib.sha256(_raw(public_key)).hexdigest()[:16]


def public_key_entry(public_key: Ed25519PublicKey, name: str = "", since: str | None = None) -> dict:
    """The ``maintainers.json`` entry of a public key."""
    since = since or _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d")
    return {"id": key_id(public_key), "ed25519_public": base64.b64encode(_raw(public_key)).decode(),
            "name": name, "since": since}


def generate_key(path: Path) -> Ed25519PublicKey:
    """Write a new private key to ``path`` (PEM, mode 0600, atomically; an existing file is never
    overwritten); return its public key."""
    path = Path(path).expanduser()
    if path.exists() or path.is_symlink():
        raise SigningError(f"{path}: already exists (not overwritten)")
    try:
        path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    except OSError as exc:
        raise SigningError(f"{path.parent}: cannot create ({exc.strerror})") from None
    key = Ed25519PrivateKey.generate()
    pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                            serialization.NoEncryption())
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        try:
            os.fchmod(fd, 0o600)
            os.write(fd, pem)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.link(tmp, path)          # atomic, and fails if path exists meanwhile
    except FileExistsError:
        raise SigningError(f"{path}: already exists (not overwritten)") from None
    except OSError as exc:
        raise SigningError(f"{path}: cannot write ({exc.strerror})") from None
    finally:
        try:
            os.unlink(tmp)
        except OSError:
            pass
    return key.public_key()


def load_private_key(path: Path) -> Ed25519PrivateKey:
    """The Ed25519 private key in the PEM file ``path``; one-line errors naming the file."""
    path = Path(path).expanduser()
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SigningError(f"{path}: cannot read the private key ({exc.strerror})") from None
    try:
        key = serialization.load_pem_private_key(data, password=None)
    except TypeError:
        raise SigningError(f"{path}: the private key is encrypted (smcbench reads unencrypted "
                           f"PEM keys of mode 0600)") from None
    except (ValueError, UnsupportedAlgorithm):
        raise SigningError(f"{path}: not a PEM private key") from None
    if not isinstance(key, Ed25519PrivateKey):
        raise SigningError(f"{path}: not an Ed25519 private key ({type(key).__name__})")
    return key


def _b64(text: Any, size: int, what: str, where: str) -> bytes:
    if not isinstance(text, str):
        raise SigningError(f"{where}: {what} must be a base64 string")
    try:
        raw = base64.b64decode(text.encode("ascii"), validate=True)
    except (binascii.Error, UnicodeEncodeError):
        raise SigningError(f"{where}: {what} is not valid base64") from None
    if len(raw) != size:
        raise SigningError(f"{where}: {what} has {len(raw)} bytes, not {size}")
    return raw


def trusted_keys(path: Path | None = None) -> dict[str, Ed25519PublicKey]:
    """The maintainers' published public keys (``smcbench/keys/maintainers.json``) by key id."""
    path = Path(path) if path is not None else KEYS_FILE
    entries = read_json(path, "maintainer keys", SigningError)
    if not isinstance(entries, list):
        raise SigningError(f"{path}: must hold a list of keys")
    out: dict[str, Ed25519PublicKey] = {}
    for i, entry in enumerate(entries):
        where = f"{path}: key {i}"
        if not isinstance(entry, dict) or not all(isinstance(entry.get(f), str)
                                                  for f in ("id", "ed25519_public", "name", "since")):
            raise SigningError(f"{where}: must be an object with string id, ed25519_public, "
                               f"name, since")
        pub = Ed25519PublicKey.from_public_bytes(_b64(entry["ed25519_public"], 32,
                                                      "ed25519_public", where))
        if key_id(pub) != entry["id"]:
            raise SigningError(f"{where}: id {entry['id']!r} is not the key's id {key_id(pub)!r}")
        if entry["id"] in out:
            raise SigningError(f"{where}: key {entry['id']} is listed twice")
        out[entry["id"]] = pub
    return out


def keyring(keys: Mapping[str, Ed25519PublicKey] | Iterable[Ed25519PublicKey] | None
            ) -> dict[str, Ed25519PublicKey]:
    """``keys`` as key id -> public key: a mapping as is, public keys by their id, None: the
    trusted maintainer keys."""
    if keys is None:
        return trusted_keys()
    if isinstance(keys, Mapping):
        return dict(keys)
    return {key_id(k): k for k in keys}


# -- records -----------------------------------------------------------------------------------
def _payload(record: dict[str, Any]) -> bytes:
    try:
        return canonical(record, without=("signature",))
    except (TypeError, ValueError) as exc:
        raise SigningError(f"record cannot be put in canonical JSON ({exc})") from None


def _check_sealed(record: dict[str, Any], where: str) -> None:
    digest = record.get("digest")
    try:
        ok = isinstance(digest, str) and hashlib.sha256(canonical(record)).hexdigest() == digest
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise SigningError(f"{where}: the record is not sealed (digest missing or not matching)")


def sign_record(record: dict[str, Any], private_key: Ed25519PrivateKey) -> dict[str, Any]:
    """Return the sealed ``record`` with its ``signature`` by ``private_key`` (replacing any)."""
    if not isinstance(record, dict):
        raise SigningError("a record must be a JSON object")
    _check_sealed(record, "record")
    out = {k: v for k, v in record.items() if k != "signature"}
    sig = private_key.sign(_payload(out))
    out["signature"] = {"key": key_id(private_key.public_key()),
                        "ed25519": base64.b64encode(sig).decode()}
    return out


def verify_record(record: dict[str, Any],
                  keys: Mapping[str, Ed25519PublicKey] | Iterable[Ed25519PublicKey] | None = None,
                  *, where: str = "record") -> str | None:
    """The key id of the record's valid signature by a trusted key, or None if it is unsigned.

    ``keys``: key id -> public key, or public keys (default: :func:`trusted_keys`).  A signature
    that is present but malformed, invalid or by a key not among ``keys`` raises
    :class:`SigningError` (a :class:`RecordError`), one line starting with ``where``.
    """
    if "signature" not in record:
        return None
    sig = record["signature"]
    if not isinstance(sig, dict) or set(sig) != {"key", "ed25519"}:
        raise SigningError(f"{where}: malformed signature (expected an object with exactly "
                           f"'key' and 'ed25519')")
    kid = sig["key"]
    if not isinstance(kid, str) or not _KEY_ID.fullmatch(kid):
        raise SigningError(f"{where}: malformed signature key id (16 hex digits expected)")
    raw = _b64(sig["ed25519"], 64, "signature 'ed25519'", where)
    public = keyring(keys).get(kid)
    if public is None:
        raise SigningError(f"{where}: signed by key {kid}, which is not a trusted maintainer key "
                           f"(smcbench/keys/maintainers.json)")
    _check_sealed(record, where)
    try:
        public.verify(raw, _payload(record))
    except InvalidSignature:
        raise SigningError(f"{where}: signature by key {kid} does not match the content "
                           f"(edited after signing?)") from None
    return kid


__all__ = ["generate_key", "load_private_key", "key_id", "public_key_entry", "sign_record",
           "verify_record", "trusted_keys", "keyring", "SigningError", "KEYS_FILE"]
