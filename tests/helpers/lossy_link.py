"""A lossy link between network namespaces, in userspace (for kernels without ``sch_netem``).

Each link joins the router namespace to one host namespace through two TUN devices (``IFF_TUN | IFF_NO_PI``:
bare IP packets), one in each namespace; a forwarder process copies every packet from one to the other, after
a delay, dropping a share of them at random, or all of them while the link is down. The router end is
``10.77.N.1``, the host end ``10.77.N.2`` (point to point).

The forwarder (``python -m tests.helpers.lossy_link LINK...``, LINK = ``NAME:N:ROUTER_NS:HOST_NS``) reads
commands on stdin, one a line, and answers each on stdout, so a test waits on its answers, never on a sleep:

- ``set NAME DELAY_S LOSS`` → ``ok set NAME``: from now on each packet of both directions waits DELAY_S and
  is dropped with probability LOSS (0..1);
- ``down NAME SECONDS`` → ``ok down NAME``, then ``up NAME`` once SECONDS have passed: every packet is
  dropped meanwhile, like a pulled cable;
- ``stats NAME`` → ``stats NAME FORWARDED DROPPED``.

It prints ``ready`` once every device exists. The TUN devices live as long as the forwarder.
:class:`LossyLinks` makes the namespaces, starts the forwarder, addresses both ends and drives it.
"""

from __future__ import annotations

import ctypes
import fcntl
import heapq
import os
import queue
import random
import select
import struct
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

from tests.helpers.netns import must, sh
from tests.helpers.processes import REPO

TUNSETIFF = 0x400454CA
IFF_TUN, IFF_NO_PI = 0x0001, 0x1000
CLONE_NEWNET = 0x40000000
MAX_PACKET = 65536


def open_tun(name: str, netns: str) -> int:
    """A TUN device ``name`` made in network namespace ``netns`` (its file stays usable from any namespace)."""
    libc = ctypes.CDLL(None, use_errno=True)
    home = os.open("/proc/self/ns/net", os.O_RDONLY)
    target = os.open(f"/run/netns/{netns}", os.O_RDONLY)
    try:
        if libc.setns(target, CLONE_NEWNET) != 0:
            raise OSError(ctypes.get_errno(), f"setns into {netns}")
        fd = os.open("/dev/net/tun", os.O_RDWR | os.O_NONBLOCK)
        fcntl.ioctl(fd, TUNSETIFF, struct.pack("16sH22x", name.encode(), IFF_TUN | IFF_NO_PI))
        return fd
    finally:
        if libc.setns(home, CLONE_NEWNET) != 0:
            raise OSError(ctypes.get_errno(), "setns back home")
        os.close(target)
        os.close(home)


@dataclass
class Link:
    """Both directions of one link and what is done to their packets."""

    name: str
    router_fd: int
    host_fd: int
    delay_s: float = 0.0
    loss: float = 0.0
    down_until: float = 0.0
    forwarded: int = 0
    dropped: int = 0
    peer: dict[int, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.peer = {self.router_fd: self.host_fd, self.host_fd: self.router_fd}


class Forwarder:
    """The select loop: packets in, held in a heap until due, out at the other end."""

    def __init__(self, links: list[Link], *, seed: int) -> None:
        self.links = {link.name: link for link in links}
        self.by_fd = {fd: link for link in links for fd in link.peer}
        self.random = random.Random(seed)
        self.queue: list[tuple[float, int, int, bytes]] = []  # (due, order, out fd, packet)
        self.order = 0
        self.ups: list[tuple[float, str]] = []  # (when, link) a down period ends
        self.stdin = b""

    def run(self) -> None:
        print("ready", flush=True)
        while True:
            now = time.monotonic()
            dues = [self.queue[0][0]] if self.queue else []
            dues += [when for when, _ in self.ups]
            timeout = max(0.0, min(dues) - now) if dues else None
            readable, _, _ = select.select([0, *self.by_fd], [], [], timeout)
            for fd in readable:
                if fd == 0:
                    if not self._commands():
                        return
                else:
                    self._take(fd)
            self._release(time.monotonic())

    def _take(self, fd: int) -> None:
        link = self.by_fd[fd]
        while True:
            try:
                packet = os.read(fd, MAX_PACKET)
            except BlockingIOError:
                return
            now = time.monotonic()
            if now < link.down_until or (link.loss and self.random.random() < link.loss):
                link.dropped += 1
                continue
            self.order += 1
            heapq.heappush(self.queue, (now + link.delay_s, self.order, link.peer[fd], packet))

    def _release(self, now: float) -> None:
        while self.queue and self.queue[0][0] <= now:
            _, _, out, packet = heapq.heappop(self.queue)
            try:
                os.write(out, packet)
                self.by_fd[out].forwarded += 1
            except OSError:  # the device is not up (yet): a lost packet, as on a wire
                self.by_fd[out].dropped += 1
        for when, name in [u for u in self.ups if u[0] <= now]:
            self.ups.remove((when, name))
            print(f"up {name}", flush=True)

    def _commands(self) -> bool:
        chunk = os.read(0, 4096)
        if not chunk:
            return False  # stdin closed: the test is done
        self.stdin += chunk
        while b"\n" in self.stdin:
            line, self.stdin = self.stdin.split(b"\n", 1)
            print(self._command(line.decode().split()), flush=True)
        return True

    def _command(self, words: list[str]) -> str:
        verb, name, *args = words
        link = self.links[name]
        if verb == "set":
            link.delay_s, link.loss = float(args[0]), float(args[1])
        elif verb == "down":
            link.down_until = time.monotonic() + float(args[0])
            self.ups.append((link.down_until, name))
        elif verb == "stats":
            return f"stats {name} {link.forwarded} {link.dropped}"
        return f"ok {verb} {name}"


class LossyLinks:
    """A router namespace joined to one namespace per host (``hosts``: name -> N, its subnet 10.77.N.0/24)
    by lossy links; ``ns`` maps "router" and each host to its namespace. A context manager."""

    def __init__(self, tag: str, hosts: dict[str, int]) -> None:
        self.hosts = hosts
        self.ns = {"router": f"{tag}-router", **{host: f"{tag}-{host}" for host in hosts}}
        self._lines: queue.Queue[str] = queue.Queue()
        self._unread: list[str] = []
        self._proc: subprocess.Popen | None = None

    def __enter__(self) -> LossyLinks:
        try:
            for ns in self.ns.values():
                must("ip", "netns", "add", ns)
                must("ip", "-n", ns, "link", "set", "lo", "up")
            specs = [f"{host}:{n}:{self.ns['router']}:{self.ns[host]}" for host, n in self.hosts.items()]
            self._proc = subprocess.Popen([sys.executable, "-m", "tests.helpers.lossy_link", *specs], cwd=REPO,
                                          stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
            threading.Thread(target=self._read, daemon=True).start()
            self._expect("ready", timeout_s=30)
            for host, n in self.hosts.items():
                for ns, dev, here, there in ((self.ns["router"], f"{host}r{n}", 1, 2), (self.ns[host], f"{host}h{n}", 2, 1)):
                    must("ip", "-n", ns, "addr", "add", f"10.77.{n}.{here}", "peer", f"10.77.{n}.{there}", "dev", dev)
                    must("ip", "-n", ns, "link", "set", dev, "up")
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *_exc) -> None:
        if self._proc is not None:
            self._proc.stdin.close()  # the forwarder ends at the end of its input
            try:
                self._proc.wait(10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        for ns in self.ns.values():
            sh("ip", "netns", "del", ns)

    def set(self, host: str, *, delay_s: float, loss: float) -> None:
        """Each packet of both directions of ``host``'s link waits ``delay_s`` and is lost with ``loss``."""
        self._send(f"set {host} {delay_s} {loss}")

    def down(self, host: str, seconds: float) -> None:
        """``host``'s link drops every packet for ``seconds`` from now (:meth:`wait_up` says when it is back)."""
        self._send(f"down {host} {seconds}")

    def wait_up(self, host: str, *, timeout_s: float) -> None:
        self._expect(f"up {host}", timeout_s=timeout_s)

    def stats(self, host: str) -> tuple[int, int]:
        """(packets forwarded, packets dropped) on ``host``'s link so far, both directions."""
        self._proc.stdin.write(f"stats {host}\n")
        self._proc.stdin.flush()
        _, forwarded, dropped = self._expect(f"stats {host} ", timeout_s=10).rsplit(" ", 2)
        return int(forwarded), int(dropped)

    def _send(self, line: str) -> None:
        self._proc.stdin.write(line + "\n")
        self._proc.stdin.flush()
        self._expect(f"ok {line.split()[0]} {line.split()[1]}", timeout_s=10)

    def _read(self) -> None:
        for line in self._proc.stdout:
            self._lines.put(line.strip())

    def _expect(self, start: str, *, timeout_s: float) -> str:
        """The first line from the forwarder that starts with ``start`` (others are kept for later waits)."""
        deadline = time.monotonic() + timeout_s
        while True:
            for line in self._unread:
                if line.startswith(start):
                    self._unread.remove(line)
                    return line
            try:
                self._unread.append(self._lines.get(timeout=max(0.0, deadline - time.monotonic())))
            except queue.Empty:
                code = self._proc.poll()
                raise AssertionError(f"the lossy link forwarder never said {start!r}"
                                     + (f" (it exited {code})" if code is not None else "")) from None


def main(argv: list[str]) -> None:
    links = []
    for spec in argv:
        name, n, router_ns, host_ns = spec.split(":")
        links.append(Link(name=name, router_fd=open_tun(f"{name}r{n}", router_ns),
                          host_fd=open_tun(f"{name}h{n}", host_ns)))
    Forwarder(links, seed=int(os.environ.get("LOSSY_LINK_SEED", "1"))).run()


if __name__ == "__main__":
    main(sys.argv[1:])
