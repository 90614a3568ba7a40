"""Completion webhooks: the callback URL check, the HMAC signature, one delivery attempt.

The body is the job JSON; ``X-TMT-Signature: sha256=<hex>`` is HMAC-SHA256 of ``<timestamp>.<body>`` with
the webhook secret, ``X-TMT-Timestamp`` the Unix time (receivers reject old timestamps against replays).
Retries with back-off are the worker's (``worker.webhook`` task): delivery is transient I/O.
The URL is checked at submission and again before each delivery (DNS may have changed meanwhile), and
the delivery connects to the very address that check approved: the host is not resolved a second time,
so a name that answers with a public address for the check and a private one for the connection (DNS
rebinding) reaches nothing it should not. TLS still verifies the certificate against the host name.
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


# Refused even where private receivers are allowed (tests, a compose network): cloud metadata services
# (AWS/GCP/Azure 169.254.169.254, AWS IPv6 fd00:ec2::254, Alibaba 100.100.100.200) and, below, the rest of
# link-local, multicast and the unspecified address.
METADATA = {ipaddress.ip_address(a) for a in ("169.254.169.254", "fd00:ec2::254", "100.100.100.200")}
_NAT64 = ipaddress.ip_network("64:ff9b::/96")
_IPV4_COMPATIBLE = ipaddress.ip_network("::/96")

Address = ipaddress.IPv4Address | ipaddress.IPv6Address


def _embedded(address: Address) -> list[Address]:
    """The address and every IPv4 address it carries (mapped, NAT64, IPv4-compatible, 6to4, Teredo):
    ``::ffff:127.0.0.1`` or ``64:ff9b::a00:1`` reach the IPv4 host they name."""
    out: list[Address] = [address]
    if isinstance(address, ipaddress.IPv6Address):
        if address.ipv4_mapped:
            out.append(address.ipv4_mapped)
        if address in _NAT64 or address in _IPV4_COMPATIBLE:
            out.append(ipaddress.IPv4Address(int(address) & 0xFFFFFFFF))
        if address.sixtofour:
            out.append(address.sixtofour)
        if address.teredo:
            out.extend(address.teredo)
    return out


def address_refusal(address: Address, allow_private: bool = False) -> str | None:
    """Why a webhook must not be sent to ``address`` (None if it may)."""
    for a in _embedded(address):
        if a in METADATA:
            return f"a cloud metadata address ({address})"
        if a.is_link_local or a.is_multicast or a.is_unspecified or (a.version == 4 and a.is_reserved):
            return f"a link-local, multicast or reserved address ({address})"
        if not allow_private and not a.is_global:
            return f"a non-public address ({address})"
    return None


def check_callback_url(url: str, allow_private: bool = False) -> str:
    """Return the URL if it may be called; CallbackURLError says why not."""
    resolve_callback(url, allow_private)
    return url


def resolve_callback(url: str, allow_private: bool = False) -> Address:
    """The address to deliver to, once every address the host resolves to has passed; CallbackURLError
    says why not.

    Every address must be public (``allow_private`` admits loopback and private ranges, never metadata or
    link-local). The worker resolves again just before each delivery and connects to the result.
    """
    parts = urlsplit(url)
    if parts.scheme not in ("http", "https"):
        raise CallbackURLError("the callback URL must use http or https")
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        raise CallbackURLError("the callback URL has an invalid port") from None
    if not host:
        raise CallbackURLError("the callback URL has no host")
    if parts.username or parts.password:
        raise CallbackURLError("the callback URL must not carry credentials")
    try:
        infos = socket.getaddrinfo(host, port or 443, proto=socket.IPPROTO_TCP)
    except (socket.gaierror, UnicodeError):
        raise CallbackURLError(f"the callback host {host} does not resolve") from None
    addresses = [ipaddress.ip_address(info[4][0].split("%", 1)[0]) for info in infos]
    for address in addresses:
        why = address_refusal(address, allow_private)
        if why:
            raise CallbackURLError(f"the callback host {host} resolves to {why}")
    if not addresses:
        raise CallbackURLError(f"the callback host {host} does not resolve")
    return addresses[0]


def pinned_request(url: str, address: Address) -> tuple[str, dict[str, str], dict[str, str]]:
    """(URL, headers, httpx extensions) that reach ``address`` while naming the URL's host: the Host
    header, and for https the TLS server name, which the certificate is verified against."""
    parts = urlsplit(url)
    literal = f"[{address}]" if address.version == 6 else str(address)
    netloc = f"{literal}:{parts.port}" if parts.port else literal
    host_header = f"{parts.hostname}:{parts.port}" if parts.port else str(parts.hostname)
    extensions = {"sni_hostname": str(parts.hostname)} if parts.scheme == "https" else {}
    return parts._replace(netloc=netloc).geturl(), {"Host": host_header}, extensions


def sign(secret: str, timestamp: str, body: bytes) -> str:
    mac = hmac.new(secret.encode(), timestamp.encode() + b"." + body, hashlib.sha256)
    return "sha256=" + mac.hexdigest()


def verify(secret: str, timestamp: str, body: bytes, signature: str) -> bool:
    return hmac.compare_digest(sign(secret, timestamp, body), signature)


def deliver(
    url: str, payload: dict, secret: str, timeout_s: float = 10.0, address: Address | None = None
) -> int:
    """POST the payload once, to ``address`` when given (see ``pinned_request``); returns the status code,
    raises httpx.HTTPError on a transport fault."""
    body = json.dumps(payload, separators=(",", ":")).encode()
    timestamp = str(int(time.time()))
    headers = {
        "Content-Type": "application/json",
        "User-Agent": "tmt-webhook/1",
        "X-TMT-Timestamp": timestamp,
        "X-TMT-Signature": sign(secret, timestamp, body),
    }
    extensions: dict[str, str] = {}
    if address is not None:
        url, host, extensions = pinned_request(url, address)
        headers |= host
    # No redirects: a redirect could point at an address the check refused.
    with httpx.Client(timeout=timeout_s, follow_redirects=False) as client:
        request = client.build_request("POST", url, content=body, headers=headers, extensions=extensions)
        return client.send(request).status_code
