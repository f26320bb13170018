"""What a process does with its UDP sockets, read from the kernel's /proc tables (Linux).

- :func:`udp_sockets`: every IPv4/IPv6 UDP socket of a process with its fd, inode, bound address
  and receive queue (``/proc/<pid>/fd`` matched to ``/proc/<pid>/net/udp{,6}`` by inode).
- :func:`read_fds`: the fds some thread of the process waits to read: a thread blocked in
  ``recvfrom``/``recvmsg``/``read``... names its fd as the first argument in
  ``/proc/<pid>/task/<tid>/syscall``; a thread in ``poll``/``select`` names an array we read from
  ``/proc/<pid>/mem``; a thread in ``epoll_wait`` waits on every fd its epoll instance watches
  (``/proc/<pid>/fdinfo/<epfd>``). Registration alone is not reading: asio registers every
  socket it opens with its reactor's epoll, and nothing takes data unless a thread waits there.
- :func:`queued_bytes` / :func:`send_to`: datagrams sent over loopback to a socket, and what the
  kernel holds for it, to show whether the process ever takes them.
"""
from __future__ import annotations

import os
import platform
import socket
import struct
import time
from dataclasses import dataclass

# Syscalls whose first argument is the fd the thread reads; and those that wait on many fds.
_READS = {"x86_64": {0: "read", 17: "pread64", 19: "readv", 45: "recvfrom", 47: "recvmsg",
                     299: "recvmmsg"},
          "aarch64": {63: "read", 67: "pread64", 65: "readv", 207: "recvfrom", 212: "recvmsg",
                      243: "recvmmsg"}}
_POLLS = {"x86_64": {7: "poll", 271: "ppoll"}, "aarch64": {73: "ppoll"}}
_SELECTS = {"x86_64": {23: "select", 270: "pselect6"}, "aarch64": {72: "pselect6"}}
_EPOLL_WAITS = {"x86_64": {232, 281, 441}, "aarch64": {22, 441}}


@dataclass(frozen=True)
class UdpSocket:
    fd: int
    inode: int
    ip: str
    port: int
    rx_queue: int  # bytes the kernel holds for the process to read (skb sizes)

    @property
    def loopback(self) -> bool:
        return self.ip.startswith("127.") or self.ip == "::1"


def _decode_ip(hexaddr: str) -> str:
    raw = bytes.fromhex(hexaddr)
    if len(raw) == 4:
        return socket.inet_ntop(socket.AF_INET, raw[::-1])
    words = b"".join(raw[i:i + 4][::-1] for i in range(0, 16, 4))
    return socket.inet_ntop(socket.AF_INET6, words)


def socket_inodes(pid: int) -> dict[int, int]:
    """inode -> fd for every socket fd of ``pid``."""
    out = {}
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:  # closed meanwhile
            continue
        if target.startswith("socket:["):
            out[int(target[8:-1])] = int(fd)
    return out


def udp_sockets(pid: int) -> list[UdpSocket]:
    """Every UDP socket ``pid`` holds, sorted by address and port."""
    inodes = socket_inodes(pid)
    found = []
    for table in ("udp", "udp6"):
        try:
            lines = open(f"/proc/{pid}/net/{table}").read().splitlines()[1:]
        except FileNotFoundError:
            continue
        for line in lines:
            f = line.split()
            inode = int(f[9])
            if inode in inodes:
                ip, port = f[1].split(":")
                rx = int(f[4].split(":")[1], 16)
                found.append(UdpSocket(inodes[inode], inode, _decode_ip(ip), int(port, 16), rx))
    return sorted(found, key=lambda s: (s.ip, s.port))


def epoll_watches(pid: int, epfd: int) -> set[int]:
    """The fds epoll instance ``epfd`` of ``pid`` watches."""
    try:
        return {int(line.split()[1]) for line in open(f"/proc/{pid}/fdinfo/{epfd}")
                if line.startswith("tfd:")}
    except OSError:
        return set()


def _pollfds(pid: int, addr: int, count: int) -> set[int]:
    with open(f"/proc/{pid}/mem", "rb") as mem:
        mem.seek(addr)
        raw = mem.read(8 * count)
    return {struct.unpack_from("i", raw, 8 * k)[0] for k in range(count)} - {-1}


def _selectfds(pid: int, nfds: int, addr: int) -> set[int]:
    if not addr:
        return set()
    with open(f"/proc/{pid}/mem", "rb") as mem:
        mem.seek(addr)
        bits = int.from_bytes(mem.read((nfds + 7) // 8), "little")
    return {fd for fd in range(nfds) if bits >> fd & 1}


def blocked_reads(pid: int) -> tuple[set[int], list[str]]:
    """(fds threads of ``pid`` are blocked reading now, one line per thread for messages)."""
    arch = platform.machine()
    reads, polls, selects = _READS[arch], _POLLS[arch], _SELECTS[arch]
    fds, lines = set(), []
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            comm = open(f"/proc/{pid}/task/{tid}/comm").read().strip()
            call = open(f"/proc/{pid}/task/{tid}/syscall").read().split()
        except OSError:  # the thread ended meanwhile
            continue
        lines.append(f"{tid} {comm}: {' '.join(call[:4])}")
        if not call or not call[0].lstrip("-").isdigit():
            continue  # "running": not blocked in a syscall right now
        nr, args = int(call[0]), [int(a, 16) for a in call[1:7]]
        if nr in reads:
            fds.add(args[0])
        elif nr in polls:
            fds |= _pollfds(pid, args[0], args[1])
        elif nr in selects:
            fds |= _selectfds(pid, args[0], args[1])
        elif nr in _EPOLL_WAITS[arch]:
            fds |= epoll_watches(pid, args[0])
    return fds, lines


def read_fds(pid: int, samples: int = 25) -> tuple[set[int], list[str]]:
    """Union over ``samples`` looks, 20 ms apart, of :func:`blocked_reads`: a thread busy
    between two reads at one look is blocked at another. Returns the last look's thread lines."""
    seen, lines = set(), []
    for _ in range(samples):
        fds, lines = blocked_reads(pid)
        seen |= fds
        time.sleep(0.02)
    return seen, lines


def send_to(port: int, count: int, size: int = 64) -> None:
    """``count`` datagrams of junk (not RTPS: any DDS reader drops them) to 127.0.0.1:``port``."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for k in range(count):
            s.sendto(bytes([k % 256]) * size, ("127.0.0.1", port))


def queued_bytes(pid: int, inode: int) -> int:
    """The receive queue the kernel holds for socket ``inode`` of ``pid`` (0 if it is gone)."""
    return next((s.rx_queue for s in udp_sockets(pid) if s.inode == inode), 0)
