"""Where a webhook may go: public addresses only, checked when the URL is given and again when the
sender connects (a name may resolve elsewhere by then: DNS rebinding), with one deadline for the
whole delivery.

The sender connects to the address it checked, never to a second resolution of the name; TLS
still verifies the certificate against the name.  ``allow_private`` (``BENCH_WEBHOOK_ALLOW_PRIVATE``)
lets a lab deliver to its own network, and the tests to loopback.
"""

from __future__ import annotations

import ipaddress
import socket
import time
from urllib.parse import urlsplit

import httpcore
import httpx


def address_refusal(ip: str) -> str | None:
    """Why a webhook may not go to ``ip`` (None: it may): anything that is not a public unicast
    address, e.g. loopback, private, link-local (cloud metadata at 169.254.169.254), multicast,
    reserved, or an IPv6 form of one of them."""
    address = ipaddress.ip_address(ip.split("%", 1)[0])
    if isinstance(address, ipaddress.IPv6Address) and address.ipv4_mapped is not None:
        address = address.ipv4_mapped
    for kind in ("loopback", "private", "link_local", "multicast", "reserved", "unspecified"):
        if getattr(address, f"is_{kind}"):
            return f"{ip} is a {kind.replace('_', '-')} address"
    if not address.is_global:
        return f"{ip} is not a public address"
    return None


def resolve(host: str, port: int) -> list[str]:
    """Every address ``host`` resolves to (a numeric host, in any form inet_aton takes, to itself)."""
    infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    return list(dict.fromkeys(str(info[4][0]) for info in infos))


def url_refusal(url: str, allow_private: bool = False) -> str | None:
    """Why the server may not POST to ``url`` (None: it may).  Resolves the host now."""
    parts = urlsplit(url)
    if parts.scheme not in ("http", "https") or not parts.hostname:
        return "an http or https URL with a host is needed"
    if parts.username or parts.password:
        return "credentials in the URL are not accepted"
    try:
        port = parts.port or (443 if parts.scheme == "https" else 80)
        addresses = resolve(parts.hostname, port)
    except (OSError, ValueError, UnicodeError) as exc:
        return f"{parts.hostname} does not resolve ({exc})"
    if allow_private:
        return None
    for ip in addresses:
        reason = address_refusal(ip)
        if reason:
            return f"{parts.hostname} resolves to {reason}; callbacks go to public addresses only"
    return None


class _DeadlineStream(httpcore.NetworkStream):
    """A connection whose every read and write ends by the delivery's deadline."""

    def __init__(self, stream: httpcore.NetworkStream, deadline: float):
        self._stream, self._deadline = stream, deadline

    def _left(self, timeout: float | None) -> float:
        left = self._deadline - time.monotonic()
        if left <= 0:
            raise httpcore.ReadTimeout("the delivery's deadline passed")
        return left if timeout is None else min(timeout, left)

    def read(self, max_bytes: int, timeout: float | None = None) -> bytes:
        return self._stream.read(max_bytes, self._left(timeout))

    def write(self, buffer: bytes, timeout: float | None = None) -> None:
        self._stream.write(buffer, self._left(timeout))

    def close(self) -> None:
        self._stream.close()

    def start_tls(self, ssl_context, server_hostname=None, timeout=None):
        return _DeadlineStream(self._stream.start_tls(ssl_context, server_hostname, self._left(timeout)),
                               self._deadline)

    def get_extra_info(self, info: str):
        return self._stream.get_extra_info(info)


class _CheckedBackend(httpcore.SyncBackend):
    """Connects only to an address that passes :func:`address_refusal`, the one it checked."""

    def __init__(self, deadline: float, allow_private: bool):
        self._deadline, self._allow_private = deadline, allow_private

    def connect_tcp(self, host, port, timeout=None, local_address=None, socket_options=None):
        addresses = resolve(host, port)
        if not self._allow_private:
            for ip in addresses:
                reason = address_refusal(ip)
                if reason:
                    raise httpcore.ConnectError(f"{host} now resolves to {reason}")
        timeout = min(timeout or 10.0, max(0.0, self._deadline - time.monotonic()))
        stream = super().connect_tcp(addresses[0], port, timeout, local_address, socket_options)
        return _DeadlineStream(stream, self._deadline)


class CheckedTransport(httpx.HTTPTransport):
    """httpx's transport over :class:`_CheckedBackend`: one delivery, ``seconds`` in all."""

    def __init__(self, seconds: float, allow_private: bool = False):
        super().__init__()
        ssl_context = self._pool._ssl_context
        self._pool = httpcore.ConnectionPool(ssl_context=ssl_context, max_connections=1,
                                             network_backend=_CheckedBackend(time.monotonic() + seconds,
                                                                             allow_private))
