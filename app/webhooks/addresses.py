"""Where a webhook may go: public addresses only, checked when the URL is given and again when the
sender connects (a name may resolve elsewhere by then: DNS rebinding), with one deadline for the
whole delivery.

The sender connects to the address it checked, never to a second resolution of the name; TLS
still verifies the certificate against the name.  ``allow_private`` (``BENCH_WEBHOOK_ALLOW_PRIVATE``)
lets a lab deliver to its own network, and the tests to loopback, but never to a metadata
service, link-local, unspecified, multicast or reserved address.  Only the ports of ``ports``
(``BENCH_WEBHOOK_PORTS``, 80 and 443 by default) are called.
"""

from __future__ import annotations

import ipaddress
import socket
import time
from collections.abc import Collection
from urllib.parse import urlsplit

import httpcore
import httpx

DEFAULT_PORTS = (80, 443)

# Where an IPv6 address stands for an IPv4 one, it is judged by that one: the packets go to the
# IPv4 host (through a translator or a relay), and ``[2002:a9fe:a9fe::]`` is the metadata service
# as surely as 169.254.169.254 is.  Mapped (::ffff:0:0/96) and compatible (::/96) forms carry it
# in the low 32 bits, as NAT64 does (64:ff9b::/96, RFC 6052; its local-use 64:ff9b:1::/48, RFC
# 8215); 6to4 (2002::/16) in bits 16-48; Teredo (2001::/32) its server in bits 32-64 and the
# client, inverted, in the low 32 (``ipaddress`` decodes both).
_LOW_32_BITS = (ipaddress.ip_network("64:ff9b::/96"), ipaddress.ip_network("64:ff9b:1::/48"))
_COMPATIBLE = ipaddress.ip_network("::/96")

# Cloud metadata services that an allowance for private addresses must not open either: AWS's
# IPv6 one lies in the unique-local range, Alibaba's in the shared (carrier-grade NAT) range.  The
# usual 169.254.169.254 is link-local, which is never allowed.
METADATA = frozenset(ipaddress.ip_address(a) for a in ("169.254.169.254", "fd00:ec2::254", "100.100.100.200"))
# What BENCH_WEBHOOK_ALLOW_PRIVATE opens besides loopback: a lab's own networks (RFC 1918, RFC 4193).
PRIVATE_NETWORKS = tuple(ipaddress.ip_network(n) for n in ("10.0.0.0/8", "172.16.0.0/12", "192.168.0.0/16",
                                                           "fc00::/7"))


def embedded_ipv4(address: ipaddress.IPv6Address) -> list[ipaddress.IPv4Address]:
    """The IPv4 addresses an IPv6 address stands for (mapped, compatible, NAT64, 6to4, Teredo);
    empty for a native one.  ``::`` and ``::1`` are not compatible forms: they are themselves."""
    if address.ipv4_mapped is not None:
        return [address.ipv4_mapped]
    if address.sixtofour is not None:
        return [address.sixtofour]
    if address.teredo is not None:
        return list(address.teredo)
    low = ipaddress.IPv4Address(int(address) & 0xFFFFFFFF)
    if any(address in network for network in _LOW_32_BITS):
        return [low]
    if address in _COMPATIBLE and int(address) > 1:
        return [low]
    return []


def _refusal(address: ipaddress.IPv4Address | ipaddress.IPv6Address, allow_private: bool) -> str | None:
    """Why one address (not one standing for another) is refused; the order gives the most
    telling reason (``::1`` is loopback before it is reserved)."""
    if address in METADATA:
        return "a cloud metadata address"
    if address.is_unspecified:
        return "an unspecified address"
    if address.is_loopback:
        return None if allow_private else "a loopback address"
    for kind in ("link_local", "multicast", "reserved"):
        if getattr(address, f"is_{kind}"):
            return f"a {kind.replace('_', '-')} address"
    if any(address in network for network in PRIVATE_NETWORKS):
        return None if allow_private else "a private address"
    if not address.is_global:
        return "not a public address"
    return None


def address_refusal(ip: str, allow_private: bool = False) -> str | None:
    """Why a webhook may not go to ``ip`` (None: it may).

    Only public unicast addresses are allowed, judged on the IPv4 address that an IPv6 form
    stands for (:func:`embedded_ipv4`).  ``allow_private`` (BENCH_WEBHOOK_ALLOW_PRIVATE) also
    allows loopback and the private networks of PRIVATE_NETWORKS, never a metadata service,
    link-local, unspecified, multicast or reserved address, nor any other non-public range (the
    shared 100.64.0.0/10, documentation, benchmarking, 0.0.0.0/8...)."""
    address = ipaddress.ip_address(ip.split("%", 1)[0])
    candidates: list[ipaddress.IPv4Address | ipaddress.IPv6Address] = [address]
    if isinstance(address, ipaddress.IPv6Address):
        candidates = list(embedded_ipv4(address)) or candidates
    for candidate in candidates:
        reason = _refusal(candidate, allow_private)
        if reason:
            return f"{ip} is {reason}" + (f" ({candidate})" if candidate != address else "")
    return None


def port_refusal(port: int, ports: Collection[int] = DEFAULT_PORTS) -> str | None:
    """Why a webhook may not go to ``port`` (None: it may): only those of BENCH_WEBHOOK_PORTS,
    80 and 443 by default, so that a callback cannot knock on a host's other services (SSH, a
    database, a cache) even where the address is allowed."""
    if port in ports:
        return None
    return f"port {port} is not a callback port (allowed: {', '.join(map(str, sorted(ports)))}; BENCH_WEBHOOK_PORTS)"


def resolve(host: str, port: int) -> list[str]:
    """Every address ``host`` resolves to (a numeric host, in any form inet_aton takes, to itself)."""
    infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    return list(dict.fromkeys(str(info[4][0]) for info in infos))


def url_refusal(url: str, allow_private: bool = False, ports: Collection[int] = DEFAULT_PORTS) -> str | None:
    """Why the server may not POST to ``url`` (None: it may).  Resolves the host now."""
    parts = urlsplit(url)
    if parts.scheme not in ("http", "https") or not parts.hostname:
        return "an http or https URL with a host is needed"
    if parts.username or parts.password:
        return "credentials in the URL are not accepted"
    try:
        port = parts.port if parts.port is not None else 443 if parts.scheme == "https" else 80  # ":0" is port 0
    except ValueError as exc:
        return f"not a valid port ({exc})"
    reason = port_refusal(port, ports)
    if reason:
        return reason
    try:
        addresses = resolve(parts.hostname, port)
    except (OSError, ValueError, UnicodeError) as exc:
        return f"{parts.hostname} does not resolve ({exc})"
    for ip in addresses:
        reason = address_refusal(ip, allow_private)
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
    """Connects only to a port that passes :func:`port_refusal` and an address that passes
    :func:`address_refusal`, the one it checked."""

    def __init__(self, deadline: float, allow_private: bool, ports: Collection[int]):
        self._deadline, self._allow_private, self._ports = deadline, allow_private, ports

    def connect_tcp(self, host, port, timeout=None, local_address=None, socket_options=None):
        # Again at send time: the callback was accepted under the settings of its submission.
        reason = port_refusal(port, self._ports)
        if reason:
            raise httpcore.ConnectError(reason)
        addresses = resolve(host, port)
        for ip in addresses:
            reason = address_refusal(ip, self._allow_private)
            if reason:
                raise httpcore.ConnectError(f"{host} now resolves to {reason}")
        timeout = min(timeout or 10.0, max(0.0, self._deadline - time.monotonic()))
        stream = super().connect_tcp(addresses[0], port, timeout, local_address, socket_options)
        return _DeadlineStream(stream, self._deadline)


class CheckedTransport(httpx.HTTPTransport):
    """httpx's transport over :class:`_CheckedBackend`: one delivery, ``seconds`` in all."""

    def __init__(self, seconds: float, allow_private: bool = False, ports: Collection[int] = DEFAULT_PORTS):
        super().__init__()
        ssl_context = self._pool._ssl_context
        self._pool = httpcore.ConnectionPool(ssl_context=ssl_context, max_connections=1,
                                             network_backend=_CheckedBackend(time.monotonic() + seconds,
                                                                             allow_private, ports))
