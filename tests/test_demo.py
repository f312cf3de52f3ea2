"""The main job: the whole cell as separate processes, driven over the bus."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

from mcap.reader import make_reader

from tests.helpers.processes import REPO, agent_env


def demo(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "shared.cli", "demo", *args], cwd=REPO, env=agent_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def processes_with(text: str) -> list[int]:
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if text in (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace"):
                    pids.append(int(entry.name))
            except OSError:
                continue
    return pids


def test_demo_runs_a_pick_records_it_and_summarises(tmp_path):
    proc = demo("--picks", "1", "--json", "--out", str(tmp_path), "--realtime", "0")
    out, err = proc.communicate(timeout=240)
    assert proc.returncode == 0, err
    summary = json.loads(out)
    assert summary["picks"] == 1 and len(summary["results"]) == 1
    pick = summary["results"][0]
    assert pick["object_name"] and pick["status"] in ("succeeded", "failed")
    assert pick["pixel"] is not None and pick["plan_s"] is not None
    assert "pick 1/1" in err and "cell up" in err and "1 picks" not in err and "; 1 pick\n" in err
    assert " " not in Path(summary["overlays"][0]).name
    assert Path(summary["overlays"][0]).read_bytes()[:2] == b"\xff\xd8"
    with open(summary["record"], "rb") as f:
        summary_record = make_reader(f).get_summary()
    topics = {c.topic for c in summary_record.channels.values()}
    assert {"oracle/grasp/overhead", "oracle/camera/overhead/rgbd", "oracle/arm/panda/result",
            "oracle/sim/cell/state"} <= topics
    assert not processes_with(tmp_path.name)  # no agent left behind


def test_demo_says_which_agent_died(tmp_path):
    proc = demo("--picks", "1", "--out", str(tmp_path), "--robot-mjcf", str(tmp_path / "missing.xml"), "--no-record")
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 1
    assert "arm exited" in out + err


def test_ctrl_c_stops_every_agent(tmp_path):
    proc = demo("--picks", "50", "--out", str(tmp_path), "--no-record")
    endpoint = None
    for line in proc.stdout:
        if line.startswith("cell up"):
            endpoint = line.split("router ")[1].split(")")[0]
            break
    assert endpoint, proc.stderr.read()
    assert processes_with(endpoint)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=30) == 130
    assert not processes_with(endpoint)
    summary = json.loads((tmp_path / "summary.json").read_text())  # what was done is kept
    assert summary["interrupted"] is True and summary["picks"] == len(summary["results"])


def test_file_names_need_no_quotes():
    from shared.clients.demo import file_name_part, plural

    assert file_name_part("frying pan") == "frying-pan" and file_name_part("toothpaste  tube") == "toothpaste-tube"
    assert (plural(1, "pick"), plural(3, "pick")) == ("1 pick", "3 picks")
