"""The cell across hosts under faults of its links and its router.

Namespaces as in tests/test_across_hosts.py (a router host; a robot host with the arm and the camera; a GPU host
with the reasoner; an operator host), joined by the userspace lossy links of tests/helpers/lossy_link.py
(this kernel has no ``sch_netem``), plain TCP, shared memory off so every byte crosses the links. Each test
prints its figure (``pytest -s``). Skipped where network namespaces cannot be made (not root, no ``ip``).
"""

from __future__ import annotations

import json
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from tests.helpers.lossy_link import LossyLinks
from tests.helpers.netns import Hosts, netns_unavailable
from tests.helpers.processes import REPO, agent_env

TAG = f"of{os.getpid() % 100000}"
HOSTS = {"robot": 1, "gpu": 2, "op": 3}  # subnet 10.77.N.0/24: the router is .1, the host .2
PORT = 7447
DOWN_S = 15.0
SEED = 6  # the geometric oracle's grasps of the box lift it in scenes 6..16 (not in 4 and 5, where it stands far out)
SHM_OFF = "{ scouting: { multicast: { enabled: false } }, transport: { shared_memory: { enabled: false } } }"


class Cell:
    """The running cell: its links, its processes, and the operator's commands."""

    def __init__(self, links: LossyLinks, hosts: Hosts, config: Path) -> None:
        self.links, self.hosts, self.config = links, hosts, config

    def via(self, host: str) -> list[str]:
        return ["--config", str(self.config), "--mode", "client", "--connect", f"tcp/10.77.{HOSTS[host]}.1:{PORT}"]

    def start_router(self) -> None:
        since = len(self.hosts.log("router")) if (self.hosts.logs / "router.log").exists() else 0  # a restart
        self.hosts.start("router", "router", "router", "--config", str(self.config), "--listen", f"tcp/0.0.0.0:{PORT}")
        self.hosts.wait_line("router", "router ready", since=since, timeout_s=60)

    def command(self, *args: str) -> subprocess.Popen:
        return subprocess.Popen(["ip", "netns", "exec", self.links.ns["op"], sys.executable, "-m", "shared.cli",
                                 "command", *args, *self.via("op"), "--arm-timeout", "120", "--json"],
                                cwd=REPO, env=agent_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def results(self, proc: subprocess.Popen, *, timeout_s: float = 240) -> list[dict]:
        """The pick results a command printed; asserts it ended well."""
        out, err = proc.communicate(timeout=timeout_s)
        self.hosts.check()
        assert proc.returncode == 0, err + out
        return [r for r in map(json.loads, out.splitlines()) if "status" in r]

    def picks(self, count: int) -> list[dict]:
        """``count`` picks, each of a new scene (seeds from ``SEED``), in one command."""
        return self.results(self.command("auto", "--count", str(count), "--object", "cardboard box",
                                         "--seed", str(SEED)))

    def pick_during(self, fault) -> tuple[dict, float, float]:
        """A pick, with ``fault()`` run once the arm has asked for its grasp; (its result, when it asked, when
        ``fault`` returned), monotonic."""
        since = len(self.hosts.log("arm"))
        proc = self.command("auto", "--count", "1", "--object", "cardboard box", "--seed", str(SEED))
        self.hosts.wait_line("arm", "asked overhead for a grasp", since=since, timeout_s=120)
        asked = time.monotonic()
        fault()
        healed = time.monotonic()
        (result,) = self.results(proc)
        return result, asked, healed


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    why = netns_unavailable(TAG)
    if why:
        pytest.skip(why)
    logs = tmp_path_factory.mktemp("faults")
    config = logs / "shm-off.json5"
    config.write_text(SHM_OFF)
    with LossyLinks(TAG, HOSTS) as links:
        hosts = Hosts(links.ns, logs)
        cell = Cell(links, hosts, config)
        try:
            cell.start_router()
            hosts.start("robot", "arm", "arm", *cell.via("robot"), "--realtime", "0", "--unsigned")
            hosts.start("robot", "camera", "camera", *cell.via("robot"), "--source", "mujoco", "--world", "cell",
                        "--camera", "overhead", "--rate", "5", "--rgb-encoding", "jpeg",
                        "--depth-encoding", "png_depth_u16_mm")
            hosts.start("gpu", "reasoner", "reasoner", *cell.via("gpu"), "--oracle", "geometric")
            yield cell
        finally:
            hosts.stop()


@pytest.fixture
def clean_links(cell):
    yield cell
    for host in HOSTS:
        cell.links.set(host, delay_s=0.0, loss=0.0)


def _delay_and_loss(cell: Cell, *, baseline: int, impaired: int) -> None:
    cell.picks(1)  # a first pick warms every agent up: not part of the baseline
    before = cell.picks(baseline)
    dropped_before = sum(cell.links.stats(h)[1] for h in ("robot", "gpu"))
    for host in ("robot", "gpu"):
        cell.links.set(host, delay_s=0.05, loss=0.01)
    after = cell.picks(impaired)
    dropped = sum(cell.links.stats(h)[1] for h in ("robot", "gpu")) - dropped_before
    assert [r["status"] for r in after] == ["succeeded"] * impaired, after
    wait = [statistics.median(r["timings_s"]["wait_grasp"] for r in rs) for rs in (before, after)]
    total = [statistics.median(r["timings_s"]["total"] for r in rs) for rs in (before, after)]
    print(f"\n50 ms + 1 % both ways on robot and gpu links: {len(after)}/{impaired} picks succeeded "
          f"({dropped} packets lost); median grasp wait {wait[1]:.2f} s vs {wait[0]:.2f} s without, "
          f"pick {total[1]:.2f} s vs {total[0]:.2f} s")


def test_picks_hold_under_delay_and_loss(clean_links) -> None:
    _delay_and_loss(clean_links, baseline=1, impaired=2)


@pytest.mark.slow
def test_many_picks_hold_under_delay_and_loss(clean_links) -> None:
    _delay_and_loss(clean_links, baseline=6, impaired=6)


@pytest.mark.parametrize("host", ["gpu", pytest.param("robot", marks=pytest.mark.slow)])
def test_a_link_down_15_s_mid_request_heals(clean_links, host) -> None:
    cell = clean_links
    since = len(cell.hosts.log("arm"))

    def pull_the_cable() -> None:
        cell.links.down(host, DOWN_S)
        cell.links.wait_up(host, timeout_s=DOWN_S + 10)

    result, asked, up = cell.pick_during(pull_the_cable)
    assert result["status"] == "succeeded", result
    again = cell.hosts.log("arm")[since:]
    assert "asking again" in again, again[-3000:]
    after_up = result["timings_s"]["wait_grasp"] - (up - asked)
    assert after_up < 10.0, result  # well within the 60 s budget, not its timeout
    print(f"\n{host} link down {DOWN_S:g} s mid-request: the grasp came {after_up:.2f} s after the link returned; "
          f"pick {result['timings_s']['total']:.2f} s in all")


@pytest.mark.slow
def test_an_operator_cut_off_while_the_pick_ends_gets_its_result_when_back(clean_links) -> None:
    """The result goes out while the operator's link is down past the lease: lost on the wire; the command asks
    the arm for it again once the arm's token is back."""
    cell = clean_links

    def pull_the_cable() -> None:
        down = time.monotonic()
        cell.links.down("op", DOWN_S)
        cell.hosts.wait_line("arm", "succeeded: lifted", since=since, timeout_s=60)
        assert time.monotonic() - down < DOWN_S - 1.0, "the pick ended after the link was back: nothing lost"
        cell.links.wait_up("op", timeout_s=DOWN_S + 10)

    since = len(cell.hosts.log("arm"))
    result, asked, up = cell.pick_during(pull_the_cable)
    printed = time.monotonic()
    assert result["status"] == "succeeded", result
    assert printed - up < 10.0
    t = result["timings_s"]
    print(f"\noperator link down {DOWN_S:g} s while the pick ended: its result printed {printed - up:.2f} s after "
          f"the link returned (the pick: grasp wait {t['wait_grasp']:.2f} s, motion {t['execute_wall']:.2f} s)")


def test_the_router_killed_mid_request_comes_back_and_the_pick_succeeds(cell) -> None:
    out = cell.hosts.logs / "router-restart.mcap"
    recorder = cell.hosts.start("op", "recorder", "record", "-o", str(out), *cell.via("op"))
    cell.hosts.wait_line("recorder", "recording ", timeout_s=60)

    def kill_and_restart() -> None:
        cell.hosts.kill("router")
        cell.start_router()

    try:
        result, asked, back = cell.pick_during(kill_and_restart)
    finally:
        recorder.send_signal(signal.SIGTERM)
        assert recorder.wait(30) == 0, cell.hosts.log("recorder")[-2000:]
    assert result["status"] == "succeeded", result
    with open(out, "rb") as stream:
        stamps = [m.log_time for _, _, m in make_reader(stream).iter_messages(topics=["oracle/arm/panda/state"])]
    gap_s = max(b - a for a, b in zip(stamps, stamps[1:])) / 1e9
    assert 0.0 < gap_s < 30.0
    print(f"\nrouter SIGKILLed mid-request and restarted ({back - asked:.2f} s down): pick succeeded; "
          f"{gap_s:.2f} s gap in the recording's arm state; pick {result['timings_s']['total']:.2f} s in all")

