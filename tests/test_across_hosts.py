"""The secured cell across hosts: four network namespaces joined by veth links (a router host; a robot host
with the arm and the camera; a GPU host with the reasoner; an operator host), mutual TLS with a certificate
per role and the default-deny access control of deploy/acl.json5, signed motion. A pick succeeds, and
``zenoh get -s 'oracle/grasp/**'`` from the operator host returns the grasp.

Zenoh moves payloads of 3 KiB and more through shared memory by default, which namespaces on one machine
share: the configs made by deploy/make-certs.sh turn it off, so every byte crosses the links. The camera
sends raw frames (2.15 MB, congestion control DROP) through the router over TLS: the sessions' transmit queue
(shared.session.CELL_TX) holds enough of a frame for it to arrive. The router's log must hold no denial: every
role's rights are exactly what its job needs. Skipped where network namespaces cannot be made (not root, no ``ip``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers.netns import Hosts, must, netns_unavailable, sh
from tests.helpers.processes import REPO
from tests.helpers.secured import make_pki

TAG = f"og{os.getpid() % 100000}"
HOSTS = {"robot": 1, "gpu": 2, "op": 3}  # subnet 10.77.N.0/24: the router is .1, the host .2
PORT = 7447


@pytest.fixture(scope="module")
def hosts():
    why = netns_unavailable(TAG)
    if why:
        pytest.skip(why)
    router = f"{TAG}-router"
    names = {name: f"{TAG}-{name}" for name in HOSTS}
    try:
        sh("ip", "netns", "add", router)
        sh("ip", "-n", router, "link", "set", "lo", "up")
        for name, n in HOSTS.items():
            ns, a, b = names[name], f"{TAG}r{n}", f"{TAG}h{n}"
            for step in (["ip", "netns", "add", ns], ["ip", "-n", ns, "link", "set", "lo", "up"],
                         ["ip", "link", "add", a, "netns", router, "type", "veth", "peer", "name", b, "netns", ns],
                         ["ip", "-n", router, "addr", "add", f"10.77.{n}.1/24", "dev", a],
                         ["ip", "-n", ns, "addr", "add", f"10.77.{n}.2/24", "dev", b],
                         ["ip", "-n", router, "link", "set", a, "up"], ["ip", "-n", ns, "link", "set", b, "up"]):
                must(*step)
        yield {"router": router, **names}
    finally:
        for ns in (router, *names.values()):
            sh("ip", "netns", "del", ns)


def test_a_secured_pick_across_hosts(hosts, tmp_path) -> None:
    pki = make_pki(tmp_path / "pki", *(f"10.77.{n}.1" for n in HOSTS.values()))
    keys = tmp_path / "keys"
    assert subprocess.run([sys.executable, "-m", "shared.cli", "keys", "make", "operator", "reasoner", "--out", str(keys)],
                          cwd=REPO, capture_output=True, timeout=60).returncode == 0
    cell = Hosts(hosts, tmp_path)

    def via(role: str, host: str) -> list[str]:
        return ["--config", str(pki / f"{role}.json5"), "--connect", f"tls/10.77.{HOSTS[host]}.1:{PORT}"]

    try:
        cell.start("router", "router", "router", "--config", str(pki / "router.json5"), "--listen", f"tls/0.0.0.0:{PORT}")
        cell.start("robot", "arm", "arm", *via("arm", "robot"), "--realtime", "0",
                   "--command-key", str(keys / "operator.pub"), "--grasp-key", str(keys / "reasoner.pub"))
        cell.start("robot", "camera", "camera", *via("camera", "robot"), "--source", "mujoco", "--world", "cell",
                   "--camera", "overhead", "--rate", "5")
        cell.start("gpu", "reasoner", "reasoner", *via("reasoner", "gpu"), "--oracle", "geometric",
                   "--signing-key", str(keys / "reasoner.key"))
        def command(*args: str) -> subprocess.CompletedProcess:
            return cell.run("op", sys.executable, "-m", "shared.cli", "command", *args, *via("operator", "op"),
                            "--arm-timeout", "120", "--signing-key", str(keys / "operator.key"), "--json")

        reset = command("reset", "--object", "cardboard box", "--seed", "3", "--wait")
        cell.check()
        assert reset.returncode == 0, reset.stderr + reset.stdout
        pick = command("pick")
        cell.check()
        assert pick.returncode == 0, pick.stderr + pick.stdout
        result = json.loads(pick.stdout.strip().splitlines()[-1])
        assert result["status"] == "succeeded", result
        got = cell.run("op", str(Path(sys.executable).parent / "zenoh"), "--config", str(pki / "operator.json5"),
                       "--connect", f"tls/10.77.3.1:{PORT}", "--cfg", "queries_default_timeout:20000",
                       "get", "-s", "oracle/grasp/**", "--decoder", "msgpack", timeout=60)
        assert got.returncode == 0, got.stderr
        assert '"schema": "oracle.Grasp"' in got.stdout and "overhead" in got.stdout, got.stdout[-2000:]
        router_log = (tmp_path / "router.log").read_text()
        assert "denied" not in router_log, router_log
    finally:
        cell.stop()
