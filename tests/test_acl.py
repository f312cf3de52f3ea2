"""Least privilege by identity on a real mutual-TLS router on loopback (deploy/make-certs.sh, deploy/acl.json5):
each role can do what its job needs and nothing else; a denied message is dropped at the router."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from shared.clients.launcher import free_port
from shared.session import ZenohSettings, open_session
from tests.helpers.inbox import Inbox
from tests.helpers.secured import (
    KEYS, ROLES, make_pki, only_allowed_arrive, start_secured_router, stop_secured_router,
)


@pytest.fixture(scope="module")
def pki(tmp_path_factory) -> Path:
    return make_pki(tmp_path_factory.mktemp("pki"), "localhost", "127.0.0.1")


@pytest.fixture(scope="module")
def secured(pki):
    endpoint = f"tls/127.0.0.1:{free_port()}"
    router = start_secured_router(pki, endpoint)
    sessions = {}
    try:
        for role in ROLES:
            sessions[role] = open_session(ZenohSettings(connect=(endpoint,), config_file=str(pki / f"{role}.json5")))
        yield {**sessions, "endpoint": endpoint, "router": router}
    finally:  # the router goes even when a session could not open
        for s in sessions.values():
            s.close()
        stop_secured_router(router)


@pytest.mark.parametrize("key, allowed_role", [
    (KEYS.arm_command("panda"), "operator"),
    (KEYS.grasp("overhead"), "reasoner"),
    (KEYS.request("overhead"), "arm"),
    (KEYS.sim_state("cell"), "arm"),
])
def test_the_camera_cannot_put_what_moves_the_arm(secured, key, allowed_role) -> None:
    inbox = Inbox(secured["recorder"], key)
    try:
        seen = only_allowed_arrive(inbox, lambda p: secured[allowed_role].put(key, p),
                                   lambda p: secured["camera"].put(key, p))
    finally:
        inbox.close()
    assert b"forged" not in seen


@pytest.mark.parametrize("intruder", ["reasoner", "operator", "recorder", "viewer"])
def test_only_the_camera_puts_frames_and_readers_put_nothing(secured, intruder) -> None:
    key = KEYS.camera_rgbd("overhead")
    # Another session listens: a session's own puts reach its own subscribers without the router.
    inbox = Inbox(secured["recorder" if intruder != "recorder" else "viewer"], key)
    try:
        seen = only_allowed_arrive(inbox, lambda p: secured["camera"].put(key, p),
                                   lambda p: secured[intruder].put(key, p))
    finally:
        inbox.close()
    assert b"forged" not in seen


def test_only_the_arm_answers_the_model_query(secured) -> None:
    key = KEYS.sim_model("cell")
    queryables = [secured[role].declare_queryable(key, lambda q, r=role: q.reply(key, r.encode()), complete=False)
                  for role in ("camera", "arm")]
    try:
        answers: set[bytes] = set()
        for _ in range(50):  # until the arm's queryable is routed
            answers = {r.ok.payload.to_bytes() for r in secured["reasoner"].get(key, timeout=2.0) if r.ok is not None}
            if b"arm" in answers:
                break
        assert answers == {b"arm"}
    finally:
        for q in queryables:
            q.undeclare()


def test_the_camera_cannot_pass_for_the_arm_nor_read_commands(secured) -> None:
    fake = secured["camera"].liveliness().declare_token(KEYS.alive("arm", "fake"))
    real = secured["arm"].liveliness().declare_token(KEYS.alive("arm", "panda"))
    spy = Inbox(secured["camera"], KEYS.arm_command("*"))
    arm = Inbox(secured["arm"], KEYS.arm_command("*"))
    try:
        tokens = Inbox(secured["operator"], KEYS.alive("arm", "*"), liveliness=True)
        assert tokens.get(timeout_s=10)[0] == KEYS.alive("arm", "panda")
        only_allowed_arrive(arm, lambda p: secured["operator"].put(KEYS.arm_command("panda"), p), lambda p: None)
        with pytest.raises(Exception):
            tokens.get(timeout_s=0.5)  # the camera's "arm" token never showed
        with pytest.raises(Exception):
            spy.get(timeout_s=0.5)  # nor did the commands reach the camera
        tokens.close()
    finally:
        for x in (spy, arm):
            x.close()
        fake.undeclare()
        real.undeclare()


def test_no_one_deletes(secured) -> None:
    key = KEYS.camera_rgbd("overhead")
    inbox = Inbox(secured["recorder"], key)
    try:
        seen = only_allowed_arrive(inbox, lambda p: secured["camera"].put(key, p), lambda p: secured["camera"].delete(key))
    finally:
        inbox.close()
    assert all(p in (b"real", b"last") for p in seen)


def test_a_certificate_from_another_ca_is_refused_and_logged(secured, pki, tmp_path) -> None:
    other = make_pki(tmp_path / "other", "localhost", "127.0.0.1")
    endpoint = secured["endpoint"]
    with pytest.raises(Exception, match="[Cc]onnect|session"):
        open_session(ZenohSettings(mode="client", connect=(endpoint,), config_file=str(other / "camera.json5")))
    # trusting the cell's CA, so that it is the router that refuses the certificate
    forged = tmp_path / "forged.json5"
    forged.write_text((other / "camera.json5").read_text().replace(str(other / "ca.pem"), str(pki / "ca.pem")))
    with pytest.raises(Exception, match="[Cc]onnect|session"):
        open_session(ZenohSettings(mode="client", connect=(endpoint,), config_file=str(forged)))
    secured["router"].log.wait_for(r"WARNING .*failed TLS login: invalid peer certificate")


def test_the_router_logs_a_denied_put_once_with_who_where_and_what(secured) -> None:
    key = KEYS.arm_command("logged")
    for _ in range(50):
        secured["camera"].put(key, b"forged")
    log = secured["router"].log
    line = log.wait_for(rf"denied put on {key} from CN=camera at tls/127\.0\.0\.1:\d+ \(1 so far\)")
    assert "WARNING" in line
    inbox = Inbox(secured["arm"], key)
    try:
        only_allowed_arrive(inbox, lambda p: secured["operator"].put(key, p), lambda p: None)
    finally:
        inbox.close()
    assert len(log.matching(f"denied put on {key}")) == 1  # 50 denials, one line (then one per 10 s)
    assert not log.matching(f"denied .* on {key} from CN=operator")


def test_no_access_log_logs_no_denial(pki) -> None:
    endpoint = f"tls/127.0.0.1:{free_port()}"
    router = start_secured_router(pki, endpoint, "--no-access-log")
    try:
        def session(role: str):
            return open_session(ZenohSettings(connect=(endpoint,), config_file=str(pki / f"{role}.json5")))

        key = KEYS.arm_command("quiet")
        with session("camera") as camera, session("operator") as operator, session("arm") as arm:
            inbox = Inbox(arm, key)
            try:
                seen = only_allowed_arrive(inbox, lambda p: operator.put(key, p), lambda p: camera.put(key, p))
            finally:
                inbox.close()
        assert b"forged" not in seen
    finally:
        stop_secured_router(router)
    router.log.wait_for("stopping")  # the whole log read
    assert router.log.matching("router listening") and not router.log.matching("denied")


def test_an_identity_outside_the_acl_is_logged_when_it_connects(secured, pki, tmp_path) -> None:
    """A certificate of the cell's CA whose common name no rule names: Zenoh denies all it sends without a line
    per message; the router says so once, with its address."""
    key, cert = tmp_path / "stranger-key.pem", tmp_path / "stranger.pem"
    subprocess.run(["openssl", "req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes", "-keyout",
                    str(key), "-out", str(tmp_path / "s.csr"), "-subj", "/CN=stranger"], check=True, capture_output=True)
    (tmp_path / "s.ext").write_text("subjectAltName=DNS:stranger\nextendedKeyUsage=clientAuth\n")
    subprocess.run(["openssl", "x509", "-req", "-in", str(tmp_path / "s.csr"), "-CA", str(pki / "ca.pem"), "-CAkey",
                    str(pki / "ca-key.pem"), "-CAcreateserial", "-days", "1", "-out", str(cert),
                    "-extfile", str(tmp_path / "s.ext")], check=True, capture_output=True)
    config = tmp_path / "stranger.json5"
    config.write_text((pki / "camera.json5").read_text().replace(str(pki / "camera-key.pem"), str(key))
                      .replace(str(pki / "camera.pem"), str(cert)))
    with open_session(ZenohSettings(connect=(secured["endpoint"],), config_file=str(config))) as stranger:
        zid = str(stranger.zid())
        secured["router"].log.wait_for(rf"zid {zid} at tls/127\.0\.0\.1:\d+ matches no subject")
