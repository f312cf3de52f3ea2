"""The router's access log read from Zenoh's own lines (as Zenoh 1.10 writes them): a denied action is
logged once with who, where, what and key; Zenoh computing a declared key's permissions is not an action;
a failed login names the user from the handshake."""

from __future__ import annotations

import logging

from shared.router_audit import AccessAudit, identity, login_user

ZID = "7e993a7982e917dbf59b170242e65ee0"
SUBJECT = f"Interface(lo)+CertCommonName(camera)+Transport(Tls)+{ZID}"
ACL = "zenoh::net::routing::interceptor::access_control"
ACCEPT = "zenoh_transport::unicast::establishment::accept"


def line(level: str, thread: str, target: str, message: str) -> str:
    return f"\x1b[2m2026-12-17T12:59:09.605930Z\x1b[0m \x1b[35m{level}\x1b[0m {thread} \x1b[2m{target}\x1b[0m: {message}\n"


def audit_of(*lines: str) -> tuple[AccessAudit, list[str]]:
    records: list[str] = []

    class Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            records.append(record.getMessage())

    log = logging.getLogger("test.router.access")
    log.handlers[:] = [Keep()]
    log.propagate = False
    audit = AccessAudit(log, passthrough=log)
    for text in lines:
        audit.feed(text)
    return audit, records


ACCEPTED = line("DEBUG", "acc-0 ThreadId(05)", ACCEPT, f"New transport link accepted from {ZID} to db5e: "
                "TransportLinkUnicast { link: Link { src: tls/127.0.0.1:17462, dst: tls/127.0.0.1:57560, mtu: 49152 } }")


def test_a_declared_key_is_cached_without_logging_and_each_use_counts() -> None:
    key = "oracle/arm/panda/command"
    block = [line("TRACE", "rx-0 ThreadId(08)", ACL, f"ACL (ingress): caching permissions for `{key}` ...")]
    block += [line("TRACE", "rx-0 ThreadId(08)", ACL, f"{ZID} on {SUBJECT} is {v} to {a} (ingress) on {key}")
              for a, v in (("Query", "unauthorized"), ("Put", "unauthorized"), ("Reply", "authorized"),
                           ("Declare/Undeclare Subscriber", "unauthorized"))]
    uses = [line("TRACE", "rx-0 ThreadId(08)", ACL, f"Using cached result: {ZID} is unauthorized to Put (ingress) on {key}")
            for _ in range(3)]
    audit, records = audit_of(ACCEPTED, *block, *uses)
    assert audit.denials == 3
    assert records == [f"denied put on {key} from CN=camera at tls/127.0.0.1:57560 (1 so far)"]
    # a put on the undeclared key right after the block: the block names each action once, so this is one
    assert audit_of(ACCEPTED, *block, block[2])[0].denials == 1


def test_an_uncached_denial_and_an_egress_one() -> None:
    audit, records = audit_of(
        ACCEPTED,
        line("TRACE", "rx-0 ThreadId(09)", ACL, f"{ZID} on {SUBJECT} is unauthorized to Put (ingress) on oracle/grasp/x"),
        line("TRACE", "tx-0 ThreadId(10)", ACL, f"{ZID} on {SUBJECT} is unauthorized to Liveliness Query (egress) on oracle/alive/arm/p"),
        line("TRACE", "rx-0 ThreadId(09)", ACL, f"{ZID} on {SUBJECT} is authorized to Put (ingress) on oracle/camera/x/rgbd"))
    assert records == ["denied put on oracle/grasp/x from CN=camera at tls/127.0.0.1:57560 (1 so far)",
                       "denied liveliness_query on oracle/alive/arm/p to CN=camera at tls/127.0.0.1:57560 (1 so far)"]


def test_a_failed_login_names_user_and_address_and_is_rate_limited() -> None:
    user = b"camera"
    auth = bytes([0x42, 2 + len(user) + 32, len(user), *user, 32, *range(32)])
    open_syn = line("TRACE", "acc-1 ThreadId(06)", ACCEPT,
                    "Establishment Accept OpenSyn: tls/127.0.0.1:17461 => tls/127.0.0.1:54624. Received: TransportMessage"
                    " { body: OpenSyn(OpenSyn { lease: 10s, ext_qos: None, ext_auth: Some(ZExtZBuf { Id: 3, Value: "
                    f"ZBuf {{ slices: [[{', '.join(f'{b:02x}' for b in auth)}]] }} }}), ext_mlink: None }}) }}")
    failed = line("DEBUG", "acc-1 ThreadId(06)", ACCEPT, "UsrPwd extension - Recv OpenSyn. Invalid password. at usrpwd.rs:424.")
    audit, records = audit_of(open_syn, failed, open_syn, failed)
    assert audit.failed_logins == 2
    assert records == ["failed login: user 'camera' from tls/127.0.0.1:54624: invalid password (1 so far)"]
    moved = failed.replace("acc-1 ThreadId(06)", "acc-0 ThreadId(05)")  # the handshake's task moved thread
    assert audit_of(open_syn, moved)[1] == records


def test_identities_and_an_unmatched_client() -> None:
    assert identity("Interface(lo)+Username(arm)+Transport(Tls)+ab") == "user arm"
    assert login_user("") is None
    _, records = audit_of(
        line("INFO", "acc-0 ThreadId(05)", ACL, f"{ZID} did not match any configured ACL subject. Default permission "
             "`Deny` will be applied on all messages"), ACCEPTED,
        line(" WARN", "acc-0 ThreadId(05)", "zenoh_link_tls::unicast", "received fatal alert: DecryptError."))
    assert records[0].startswith(f"zid {ZID} at tls/127.0.0.1:57560 matches no subject")
    assert records[1] == "zenoh_link_tls::unicast: received fatal alert: DecryptError."


def test_a_refused_client_certificate() -> None:
    refused = line(" WARN", "acc-0 ThreadId(05)", "zenoh_link_tls::unicast",
                   "invalid peer certificate: BadSignature. Hint: increase the system open file limit.")
    audit, records = audit_of(refused, refused)
    assert audit.failed_logins == 2
    assert records == ["failed TLS login: invalid peer certificate: BadSignature (Zenoh names no address for it) "
                       "(1 so far)"]
