"""What the router tells a site operator about access control: one line per denied action (who, from
where, what, on which key) and one per failed login, rate limited.

Zenoh decides, this module only reports. Its access-control interceptor
(target ``zenoh::net::routing::interceptor::access_control``) writes every decision at TRACE, allowed
ones included; its handshake (``zenoh_transport::unicast::establishment::accept``) writes a refused
login at DEBUG ("UsrPwd extension - Recv OpenSyn. Invalid password.") without naming the user, after a
TRACE line with the link and the login message it received. Zenoh writes those lines to the process's
standard output; :class:`ZenohLogPipe` catches them, :class:`AccessAudit` keeps the denials and failed
logins and logs them in the cell's format; Zenoh's own warnings and errors pass through.

What Zenoh does not say, this cannot say: a client whose identity matches no ACL subject has every
message denied without a trace line (Zenoh logs once that it matched none: that line is reported).
"""

from __future__ import annotations

import fcntl
import logging
import os
import re
import sys
import threading
from dataclasses import dataclass

import zenoh

from shared.malformed import Throttle

ACL_TARGET = "zenoh::net::routing::interceptor::access_control"
ACCEPT_TARGET = "zenoh_transport::unicast::establishment::accept"
# Exactly the two targets above, verbose; the rest of Zenoh from WARN up.
ZENOH_LOG_FILTER = f"warn,{ACL_TARGET}=trace,{ACCEPT_TARGET}=trace"

_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_LINE = re.compile(r"^\S+\s+(?P<level>TRACE|DEBUG|INFO|WARN|ERROR)\s+(?:\S+\s+)?ThreadId\((?P<thread>\d+)\)\s+"
                   r"(?P<target>[\w:]+): (?P<message>.*)$")
_DECISION = re.compile(r"^(?P<zid>[0-9a-f]+) on (?P<subject>\S+) is (?P<verdict>(?:un)?authorized) to "
                       r"(?P<action>.+?) \((?P<flow>ingress|egress)\) on (?P<key>\S+)$")
_CACHED = re.compile(r"^Using cached result: (?P<zid>[0-9a-f]+) is (?P<verdict>(?:un)?authorized) to "
                     r"(?P<action>.+?) \((?P<flow>ingress|egress)\) on (?P<key>\S+)$")
_CACHING = re.compile(r"^ACL \((?:ingress|egress)\): caching permissions for `(?P<key>[^`]+)`")
_UNMATCHED = re.compile(r"^(?P<zid>[0-9a-f]+) did not match any configured ACL subject")
_ACCEPTED = re.compile(r"^New transport link accepted from (?P<zid>[0-9a-f]+) .*?dst: (?P<address>[^,\s]+)")
_OPEN_SYN = re.compile(r"^Establishment Accept OpenSyn: \S+ => (?P<address>\S+)\. Received: .*?"
                       r"ext_auth: Some\(ZExtZBuf \{.*?slices: \[\[(?P<auth>[0-9a-f, ]*)\]\]")
_LOGIN_FAILED = re.compile(r"UsrPwd extension - Recv OpenSyn\. (?P<reason>Invalid (?:user|password))\.")
# A refused TLS handshake (a client certificate of another CA...): Zenoh's warning, with a hint meant for
# another error of the same call and without the client's address.
_TLS_REFUSED = re.compile(r"^(?P<error>.+?)\. Hint: increase the system open file limit\.$")
TLS_TARGET = "zenoh_link_tls::unicast"
# A listener that cannot open fails the router's start, which says so in one line of its own (a taken port:
# "port N is in use"); Zenoh's warning for it, with source paths, would be a second line saying the same.
_EXPLAINED = (("zenoh::net::runtime::orchestrator", "Unable to open listener"),)
_IDENTITY = re.compile(r"(CertCommonName|Username)\(([^)]*)\)")
# Zenoh's words for the message kinds -> the names deploy/acl.json5 uses for them.
ACTIONS = {"Put": "put", "Delete": "delete", "Query": "query", "Reply": "reply",
           "Declare/Undeclare Subscriber": "declare_subscriber", "Declare Subscriber": "declare_subscriber",
           "Declare/Undeclare Queryable": "declare_queryable", "Declare Queryable": "declare_queryable",
           "Declare/Undeclare Liveliness Token": "liveliness_token", "Liveliness Token": "liveliness_token",
           "Undeclare Liveliness Token": "liveliness_token", "Liveliness Query": "liveliness_query",
           "Declare Liveliness Subscriber": "declare_liveliness_subscriber",
           "Undeclare Liveliness Subscriber": "declare_liveliness_subscriber"}
# What a line must contain to matter (a substring test is cheap; the router writes one line per decision).
_WORTH_READING = ("unauthorized", "caching permissions", "did not match", ACCEPT_TARGET, "WARN", "ERROR")
USRPWD_EXTENSION_ID = 2  # the user/password extension inside the handshake's auth extension
PIPE_BYTES = 1 << 20
LEVELS = {"WARN": logging.WARNING, "ERROR": logging.ERROR, "INFO": logging.INFO, "DEBUG": logging.DEBUG,
          "TRACE": logging.DEBUG}


@dataclass(frozen=True, kw_only=True)
class Denial:
    who: str
    address: str
    action: str
    flow: str
    key: str


def identity(subject: str) -> str:
    """``Interface(lo)+CertCommonName(camera)+Transport(Tls)+ZID`` -> ``CN=camera`` (or ``user camera``)."""
    found = [f"CN={v}" if k == "CertCommonName" else f"user {v}" for k, v in _IDENTITY.findall(subject)]
    return ", ".join(found) or subject


def login_user(auth_hex: str) -> str | None:
    """The user name in a handshake's auth extension (hex bytes as Zenoh prints them); None if absent."""
    data = bytes(int(b, 16) for b in auth_hex.replace(" ", "").split(",") if b)
    pos = 0
    while pos < len(data):
        header = data[pos]
        pos += 1
        if header & 0x60 != 0x40:  # only ZBuf-encoded extensions carry a body we can skip
            return None
        length, pos = _varint(data, pos)
        body = data[pos:pos + length]
        pos += length
        if header & 0x0F == USRPWD_EXTENSION_ID:
            size, start = _varint(body, 0)
            return body[start:start + size].decode("utf-8", "replace")
    return None


def _varint(data: bytes, pos: int) -> tuple[int, int]:
    value = shift = 0
    while pos < len(data):
        byte = data[pos]
        pos += 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if not byte & 0x80:
            break
    return value, pos


class AccessAudit:
    """Reads Zenoh's log lines; logs denials and failed logins on ``log``, rate limited per kind."""

    def __init__(self, log: logging.Logger, *, passthrough: logging.Logger | None = None,
                 verbatim: bool = False, interval_s: float = 10.0) -> None:
        """``verbatim``: pass every other line of Zenoh's on (a filter of the user's own, RUST_LOG), not
        only its warnings and errors."""
        self._log = log
        self._verbatim = verbatim
        self._floor = logging.DEBUG if verbatim else logging.WARNING
        self._passthrough = passthrough or logging.getLogger("zenoh")
        self._throttle = Throttle(interval_s=interval_s)
        self._who: dict[str, str] = {}          # zid -> identity, from the decisions Zenoh names it in
        self._address: dict[str, str] = {}      # zid -> remote endpoint, from the accepted link
        self._unmatched: set[str] = set()       # zids matched by no subject, waiting for their address
        self._caching: dict[str, tuple[str, set]] = {}  # thread -> (key, actions) of permissions being computed
        self._logins: dict[str, tuple[str, str | None]] = {}  # address -> (thread, user) of a login under way
        self.denials = 0
        self.failed_logins = 0

    def feed(self, raw: str) -> None:
        if not self._verbatim and not any(word in raw for word in _WORTH_READING):
            return  # an allowed decision: most of what the router writes, skipped without parsing
        m = _LINE.match(_ANSI.sub("", raw).rstrip("\n"))
        if m is None:
            return self._passthrough.info("%s", _ANSI.sub("", raw).rstrip())
        level, thread, target, message = m["level"], m["thread"], m["target"], m["message"]
        if target == ACL_TARGET:
            self._on_acl(thread, message)
        elif target == ACCEPT_TARGET:
            self._on_accept(thread, message)
        elif target == TLS_TARGET and (refused := _TLS_REFUSED.match(message)):
            return self._failed(("tls", refused["error"]), "failed TLS login: %s (Zenoh names no address for it)",
                                refused["error"])
        explained = any(target == t and message.startswith(start) for t, start in _EXPLAINED)
        if LEVELS[level] >= self._floor and not explained:
            self._passthrough.log(LEVELS[level], "%s: %s", target, message)

    def _on_acl(self, thread: str, message: str) -> None:
        if caching := _CACHING.match(message):
            self._caching[thread] = (caching["key"], set())
            return
        uncached = _DECISION.match(message)
        decision = uncached or _CACHED.match(message)
        if decision is None:
            if unmatched := _UNMATCHED.match(message):
                self._unmatched.add(unmatched["zid"])
            return
        if decision["verdict"] != "unauthorized":
            return
        zid, what = decision["zid"], (decision["action"], decision["flow"])
        block = self._caching.get(thread)
        if uncached:
            self._who[zid] = identity(uncached["subject"])
            if block is not None and block[0] == decision["key"] and what not in block[1]:
                block[1].add(what)
                return  # Zenoh computing, once per action, what a newly declared key may do: no action taken
        self._caching.pop(thread, None)
        self._deny(Denial(who=self._who.get(zid, f"zid {zid}"), address=self._address.get(zid, "unknown address"),
                          action=ACTIONS.get(decision["action"], decision["action"]), flow=decision["flow"],
                          key=decision["key"]))

    def _deny(self, d: Denial) -> None:
        self.denials += 1
        _, count, due = self._throttle.hit(("deny", d.who, d.action, d.flow, d.key))
        if due:
            towards = "from" if d.flow == "ingress" else "to"
            self._log.warning("denied %s on %s %s %s at %s (%d so far)", d.action, d.key, towards, d.who,
                              d.address, count)

    def _on_accept(self, thread: str, message: str) -> None:
        if accepted := _ACCEPTED.match(message):
            zid, address = accepted["zid"], accepted["address"]
            self._address[zid] = address
            self._logins.pop(address, None)
            if zid in self._unmatched:
                self._unmatched.discard(zid)
                self._log.warning("zid %s at %s matches no subject of the access control: everything it "
                                  "sends is denied, one by one unlogged", zid, address)
        elif open_syn := _OPEN_SYN.match(message):
            self._logins[open_syn["address"]] = (thread, login_user(open_syn["auth"]))
        elif failed := _LOGIN_FAILED.search(message):
            address, user = self._failed_login(thread)
            reason = failed["reason"].lower()
            self._failed(("login", user, address.rsplit(":", 1)[0], reason), "failed login: user %r from %s: %s",
                         user or "?", address, reason)

    def _failed(self, kind: tuple, message: str, *args: object) -> None:
        self.failed_logins += 1
        _, count, due = self._throttle.hit(kind)
        if due:
            self._log.warning(message + " (%d so far)", *args, count)

    def _failed_login(self, thread: str) -> tuple[str, str | None]:
        """The login a refusal is about: Zenoh's refusal names neither user nor link, so it is the login under
        way on the same thread, else the only one under way."""
        mine = [a for a, (t, _) in self._logins.items() if t == thread]
        candidates = mine[-1:] or (list(self._logins) if len(self._logins) == 1 else [])
        if not candidates:
            return "unknown address", None
        return candidates[0], self._logins.pop(candidates[0])[1]


class ZenohLogPipe:
    """Turns Zenoh's log on (``log_filter``, RUST_LOG syntax; the RUST_LOG variable wins when set), catches
    what it writes to standard output (fd 1) and hands each line to ``audit``; Python's own ``sys.stdout``
    keeps writing to the real standard output. A context manager: fd 1 is put back. Zenoh's log can be
    turned on once per process."""

    def __init__(self, audit: AccessAudit, *, log_filter: str = ZENOH_LOG_FILTER) -> None:
        self._audit = audit
        self._filter = log_filter
        self._saved_fd: int | None = None
        self._saved_stdout = sys.stdout
        self._thread: threading.Thread | None = None

    def __enter__(self) -> "ZenohLogPipe":
        sys.stdout.flush()
        self._saved_fd = os.dup(1)
        read_fd, write_fd = os.pipe()
        try:  # room for a burst of Zenoh's lines while the reader waits for the GIL (Linux; 64 KiB otherwise)
            fcntl.fcntl(write_fd, fcntl.F_SETPIPE_SZ, PIPE_BYTES)
        except (AttributeError, OSError):
            pass
        os.dup2(write_fd, 1)
        os.close(write_fd)
        sys.stdout = open(os.dup(self._saved_fd), "w", buffering=1, encoding="utf-8")
        self._thread = threading.Thread(target=self._pump, args=(read_fd,), name="zenoh-log", daemon=True)
        self._thread.start()
        zenoh.init_log_from_env_or(self._filter)
        return self

    def _pump(self, read_fd: int) -> None:
        with open(read_fd, encoding="utf-8", errors="replace") as lines:
            for line in lines:
                try:
                    self._audit.feed(line)
                except Exception:  # noqa: BLE001 - a line we misread must not stop the router's log
                    logging.getLogger("oracle.router").exception("cannot read Zenoh's log line %r", line)

    def __exit__(self, *exc: object) -> None:
        sys.stdout.flush()
        os.dup2(self._saved_fd, 1)  # closes the pipe's last write end: the pump sees the end
        os.close(self._saved_fd)
        sys.stdout.close()
        sys.stdout = self._saved_stdout
        self._thread.join(timeout=5.0)
