"""What a process has open on the network, from /proc (the loopback check of the ros2 tests)."""

from __future__ import annotations

import ipaddress
import os
from pathlib import Path

PROTOS = ("udp", "udp6", "tcp", "tcp6", "raw", "raw6")


def socket_inodes(pid: int) -> set[int]:
    out = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            link = os.readlink(fd)
        except OSError:  # closed meanwhile
            continue
        if link.startswith("socket:["):
            out.add(int(link[8:-1]))
    return out


def _addr(hexaddr: str) -> str:
    if len(hexaddr) == 8:
        return str(ipaddress.IPv4Address(bytes.fromhex(hexaddr)[::-1]))
    raw = bytes.fromhex(hexaddr)
    return str(ipaddress.IPv6Address(b"".join(raw[i:i + 4][::-1] for i in range(0, 16, 4))))


def inet_sockets(pid: int, inodes: set[int] | None = None) -> list[tuple[str, str, int]]:
    """(protocol, local address, local port) of every IP socket of ``pid`` (or of those of
    its sockets in ``inodes``), read from /proc/PID/net/* matched by inode to /proc/PID/fd."""
    mine = socket_inodes(pid) if inodes is None else inodes
    out = []
    for proto in PROTOS:
        try:
            lines = Path(f"/proc/{pid}/net/{proto}").read_text().splitlines()[1:]
        except OSError:
            continue
        for ln in lines:
            f = ln.split()
            if len(f) > 9 and int(f[9]) in mine:
                a, p = f[1].rsplit(":", 1)
                out.append((proto, _addr(a), int(p, 16)))
    return out


def multicast_groups() -> set[tuple[str, str]]:
    """(device, group) of every IPv4 and IPv6 multicast membership in this network namespace."""
    out = set()
    dev = None
    for ln in Path("/proc/net/igmp").read_text().splitlines()[1:]:
        if not ln.startswith("\t\t"):
            dev = ln.split()[1]
        else:
            g = ln.split()[0]
            out.add((dev, _addr(g)))
    try:
        for ln in Path("/proc/net/igmp6").read_text().splitlines():
            f = ln.split()
            out.add((f[1], str(ipaddress.IPv6Address(bytes.fromhex(f[2])))))
    except OSError:
        pass
    return out
