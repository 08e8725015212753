"""Which host names the live page answers to (no dependencies: the CLI checks its options with it)."""
from __future__ import annotations

import ipaddress
import socket

LOOPBACK_NAMES = {"localhost", "localhost."}


def is_loopback(host: str) -> bool:
    """A loopback name or address (``[::1]`` with or without brackets)."""
    if host.strip("[]").lower() in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def is_ip_literal(host: str) -> bool:
    try:
        ipaddress.ip_address(host.strip("[]"))
        return True
    except ValueError:
        return False


def own_names() -> set[str]:
    """This machine's host names, as clients elsewhere may address it."""
    names = {socket.gethostname(), socket.getfqdn()}
    return {n.lower().rstrip(".") for n in names if n}
