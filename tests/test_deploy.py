"""The deploy/ configs load, the PKI and logins are made as documented, and user/password + access control
really work on a loopback router (a denied put is dropped silently at the router)."""

from __future__ import annotations

import stat
import subprocess
from pathlib import Path

import pytest
import zenoh

from shared.clients.launcher import free_port
from shared.errors import ConfigError
from shared.session import ZenohSettings, build_config, open_session
from tests.helpers.inbox import Inbox
from tests.helpers.processes import REPO
from tests.helpers.secured import (
    KEYS, ROLES, make_pki, only_allowed_arrive, start_secured_router, stop_secured_router,
)

CONFIGS = sorted(p for p in (REPO / "deploy").glob("*.json5") if p.name != "acl.json5")


@pytest.mark.parametrize("path", CONFIGS, ids=[p.name for p in CONFIGS])
def test_config_loads(path):
    build_config(ZenohSettings(mode="client", connect=("tcp/127.0.0.1:1",), config_file=str(path)))


def test_the_acl_is_default_deny_and_names_every_role():
    conf = zenoh.Config()
    conf.insert_json5("access_control", (REPO / "deploy" / "acl.json5").read_text())
    import json

    acl = json.loads(conf.get_json("access_control"))
    assert acl["enabled"] and acl["default_permission"] == "deny"
    assert {p["id"] for p in acl["policies"]} == set(ROLES)
    assert not any("delete" in r["messages"] for r in acl["rules"])


@pytest.fixture(scope="module")
def pki_with_logins(tmp_path_factory) -> Path:
    out = make_pki(tmp_path_factory.mktemp("pki"), "localhost", "127.0.0.1")
    subprocess.run(["bash", str(REPO / "deploy" / "make-logins.sh"), str(out), "127.0.0.1"], check=True,
                   capture_output=True, timeout=60)
    return out


def test_keys_and_passwords_are_private_and_the_ca_is_made_once(pki_with_logins):
    out = pki_with_logins
    secret = [*out.glob("*-key.pem"), out / "credentials.txt", *out.glob("*-login.json5")]
    assert len(secret) == 2 * len(ROLES) + 3
    assert all(stat.S_IMODE(p.stat().st_mode) == 0o600 for p in secret)
    assert stat.S_IMODE(out.stat().st_mode) == 0o700
    ca = (out / "ca.pem").read_bytes()
    subprocess.run(["bash", str(REPO / "deploy" / "make-certs.sh"), str(out), "localhost", "127.0.0.1"], check=True,
                   capture_output=True, timeout=120)
    assert (out / "ca.pem").read_bytes() == ca  # a second run keeps the CA
    text = subprocess.run(["openssl", "x509", "-in", str(out / "router.pem"), "-noout", "-text"],
                          capture_output=True, text=True, check=True).stdout
    assert "DNS:localhost" in text and "IP Address:127.0.0.1" in text


def test_the_default_passwords_are_gone():
    assert not (REPO / "deploy" / "credentials.txt").exists()
    assert "certs/" in (REPO / ".gitignore").read_text()


def test_usrpwd_and_access_control(pki_with_logins, tmp_path):
    out = pki_with_logins
    endpoint = f"tls/127.0.0.1:{free_port()}"
    router = start_secured_router(out, endpoint, config="router-logins.json5")
    try:
        def session(role: str, config: Path | None = None) -> zenoh.Session:
            return open_session(ZenohSettings(mode="client", connect=(endpoint,),
                                              config_file=str(config or out / f"{role}-login.json5")))

        wrong = tmp_path / "wrong.json5"
        wrong.write_text((out / "camera-login.json5").read_text().replace('password: "', 'password: "x'))
        with pytest.raises(ConfigError):
            session("camera", wrong)
        router.log.wait_for(r"WARNING .*failed login: user 'camera' from tls/127\.0\.0\.1:\d+: invalid password")
        with session("camera") as camera, session("operator") as operator, session("recorder") as recorder:
            inbox = Inbox(recorder, KEYS.arm_command("panda"))
            seen = only_allowed_arrive(inbox, lambda p: operator.put(KEYS.arm_command("panda"), p),
                                       lambda p: camera.put(KEYS.arm_command("panda"), p))
            inbox.close()
        assert b"forged" not in seen
        router.log.wait_for(rf"denied put on {KEYS.arm_command('panda')} from user camera at tls/127\.0\.0\.1:\d+")
    finally:
        stop_secured_router(router)
