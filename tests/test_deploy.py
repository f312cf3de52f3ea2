"""The deploy/ configs load, and authentication + access control really work
on a loopback router (a denied put is dropped silently at the router)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import zenoh

from shared.clients.launcher import free_port
from shared.errors import ConfigError
from shared.session import ZenohSettings, build_config, open_session
from tests.helpers.inbox import Inbox
from tests.helpers.processes import REPO

CONFIGS = sorted((REPO / "deploy").glob("*.json5"))


@pytest.mark.parametrize("path", CONFIGS, ids=[p.name for p in CONFIGS])
def test_config_loads(path):
    build_config(ZenohSettings(mode="client", connect=("tcp/127.0.0.1:1",), config_file=str(path)))


def user_config(tmp_path: Path, user: str, password: str) -> str:
    path = tmp_path / f"{user}.json5"
    path.write_text('{ transport: { auth: { usrpwd: { user: "%s", password: "%s" } } } }' % (user, password))
    return str(path)


def test_usrpwd_and_access_control(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = subprocess.Popen([sys.executable, "-m", "shared.cli", "router", "--config", "deploy/router-acl.json5",
                               "--listen", endpoint], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert router.stdout.readline().startswith("router ready")

        def session(user: str, password: str) -> zenoh.Session:
            return open_session(ZenohSettings(mode="client", connect=(endpoint,),
                                              config_file=user_config(tmp_path, user, password)))

        with pytest.raises(ConfigError):
            session("camera", "wrong")
        with session("camera", "change-me-camera") as camera, session("reasoner", "change-me-reasoner") as reasoner, \
                session("operator", "change-me-operator") as operator:
            inbox = Inbox(operator, "oracle/camera/**")
            # The reasoner's frame is denied; the camera's goes through. Keep putting until the
            # allowed one arrives so the subscription has propagated, then check nothing else came.
            for i in range(100):
                reasoner.put("oracle/camera/overhead/rgbd", b"forged")
                camera.put("oracle/camera/overhead/rgbd", b"real")
                try:
                    key, payload, _ = inbox.get(timeout_s=0.1)
                    break
                except Exception:
                    continue
            else:
                raise AssertionError("the camera's frame never arrived")
            assert payload == b"real"
            reasoner.put("oracle/camera/overhead/rgbd", b"forged")
            camera.put("oracle/camera/overhead/rgbd", b"last")
            seen = []
            while not seen or seen[-1] != b"last":
                seen.append(inbox.get(timeout_s=5)[1])
            assert b"forged" not in seen
            inbox.close()
    finally:
        router.terminate()
        router.wait(5)
