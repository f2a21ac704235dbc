"""Where the viewers listen: loopback by default, and the address checked before any work."""

from __future__ import annotations

import errno
import socket

from models.errors import ConfigError

DEFAULT_HOST = "127.0.0.1"
"""Interface the viewer binds to unless told otherwise: this machine only."""
DEFAULT_PORT = 8080
"""Port the viewer listens on by default (viser takes the next free one if it is busy)."""


def check_bind(host: str, port: int) -> None:
    """Refuse, before any work, an address the viewer could not listen on.

    A port in use is fine (viser takes the next free one); a port outside 1-65535, a host
    name that does not resolve and an address that is not this machine's raise ConfigError,
    so that the viewer says why instead of waiting for a server thread that failed.

    Args:
        host: Interface to bind.
        port: Port to listen on.
    """
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise ConfigError(f"viewer port {port!r} is out of range; allowed: a whole number in [1, 65535]")
    if not isinstance(host, str) or not host:
        raise ConfigError(f"viewer host {host!r} is not an interface name or address")
    try:
        family, kind, proto, _, addr = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
    except (socket.gaierror, UnicodeError) as exc:
        raise ConfigError(f"viewer host {host!r} is not an address of this machine: {exc}") from None
    with socket.socket(family, kind, proto) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind(addr)
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                return
            why = "it is not an address of this machine" if exc.errno == errno.EADDRNOTAVAIL else exc.strerror
            raise ConfigError(f"the viewer cannot listen on {host}:{port}: {why}") from None


__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "check_bind"]
