"""Completion webhooks: the callback URL check, the HMAC signature, one delivery attempt.

The body is the job JSON; ``X-TMT-Signature: sha256=<hex>`` is HMAC-SHA256 of ``<timestamp>.<body>`` with
the webhook secret, ``X-TMT-Timestamp`` the Unix time (receivers reject old timestamps against replays).
Retries with back-off are the worker's (``worker.webhook`` task): delivery is transient I/O.
The URL is checked at submission and again before each delivery (DNS may have changed meanwhile).
"""

from __future__ import annotations

import hashlib
import hmac
import ipaddress
import json
import socket
import time
from urllib.parse import urlsplit

import httpx


class CallbackURLError(ValueError):
    """The callback URL is not allowed (scheme, host, address)."""


def check_callback_url(url: str, allow_private: bool = False) -> str:
    """Return the URL if it may be called; CallbackURLError says why not."""
    parts = urlsplit(url)
    if parts.scheme not in ("http", "https"):
        raise CallbackURLError("the callback URL must use http or https")
    if not parts.hostname:
        raise CallbackURLError("the callback URL has no host")
    if parts.username or parts.password:
        raise CallbackURLError("the callback URL must not carry credentials")
    if allow_private:
        return url
    try:
        infos = socket.getaddrinfo(parts.hostname, parts.port or 443, proto=socket.IPPROTO_TCP)
    except socket.gaierror:
        raise CallbackURLError(f"the callback host {parts.hostname} does not resolve") from None
    for info in infos:
        address = ipaddress.ip_address(info[4][0].split("%", 1)[0])
        if not address.is_global or address.is_multicast:
            raise CallbackURLError(
                f"the callback host {parts.hostname} resolves to a non-public address ({address})"
            )
    return url


def sign(secret: str, timestamp: str, body: bytes) -> str:
    mac = hmac.new(secret.encode(), timestamp.encode() + b"." + body, hashlib.sha256)
    return "sha256=" + mac.hexdigest()


def verify(secret: str, timestamp: str, body: bytes, signature: str) -> bool:
    return hmac.compare_digest(sign(secret, timestamp, body), signature)


def deliver(url: str, payload: dict, secret: str, timeout_s: float = 10.0) -> int:
    """POST the payload once; returns the status code, raises httpx.HTTPError on a transport fault."""
    body = json.dumps(payload, separators=(",", ":")).encode()
    timestamp = str(int(time.time()))
    headers = {
        "Content-Type": "application/json",
        "User-Agent": "tmt-webhook/1",
        "X-TMT-Timestamp": timestamp,
        "X-TMT-Signature": sign(secret, timestamp, body),
    }
    # No redirects: a redirect could point at an address the check refused.
    response = httpx.post(url, content=body, headers=headers, timeout=timeout_s, follow_redirects=False)
    return response.status_code
