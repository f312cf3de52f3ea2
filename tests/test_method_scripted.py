"""The scripted oracle: answers keyed by pick index, files, aiming."""

from __future__ import annotations

import json

import numpy as np
import pytest

from reasoner_agent.method.rounds import make_views
from reasoner_agent.method.views import Region, identity_view, make_view
from reasoner_agent.oracles.base import Oracle
from reasoner_agent.oracles.fakes.scripted import ScriptedOracle, cell_at
from shared.errors import ConfigError

RGB = np.zeros((480, 640, 3), np.uint8)


def views(first_index=0, grids=((3, 4), (4, 5))):
    return make_views(RGB, None, identity_view(640, 480), list(grids), round_name="initial",
                      first_index=first_index, hint=None)


def test_answers_follow_the_pick_index_not_the_call_order():
    oracle = ScriptedOracle(answers={0: 7, 5: None})
    assert isinstance(oracle, Oracle)
    late, early = views(first_index=5)[0], views()[0]
    assert oracle.select_cell(late, prompt="p").cell is None
    assert oracle.select_cell(early, prompt="p").cell == 7
    missing = oracle.select_cell(views(first_index=3)[0], prompt="p")
    assert missing.cell is None and "no answer for pick 3" in missing.error
    assert [c.index for c in oracle.calls] == [5, 0, 3]


def test_aiming_picks_the_cell_holding_the_point_or_the_nearest():
    view = views(grids=((4, 4),))[0]
    assert cell_at(view, (170.0, 130.0)) == 5  # column 1, row 1 of a 4x4 grid on 640x480
    crop = make_views(RGB, None, make_view(Region(cu=100, cv=100, width=50, height=50), target_side=480,
                                           max_zoom=4), [(3, 3)], round_name="crop", first_index=0, hint=None)[0]
    assert cell_at(crop, (600.0, 400.0)) == 8  # off the crop: the bottom-right cell is nearest


def test_script_files_and_their_errors(tmp_path):
    good = tmp_path / "good.json"
    good.write_text(json.dumps({"scene_context": "a kettle", "picks": [3, {"cell": None, "reason": "unsure"}]}))
    oracle = ScriptedOracle.from_file(good)
    assert oracle.describe(RGB, prompt="scp") == "a kettle"
    second = oracle.select_cell(views(first_index=1)[0], prompt="p")
    assert second.cell is None and second.error == "unsure"
    for content, match in [({"picks": [{"cel": 1}]}, "'cell'"), ({"picks": [{"cell": "4"}]}, "integer"),
                           ({"picks": [{"index": "x", "cell": 1}]}, "'index'"), ("text", "expected")]:
        bad = tmp_path / "bad.json"
        bad.write_text(json.dumps(content))
        with pytest.raises(ConfigError, match=match):
            ScriptedOracle.from_file(bad)
    with pytest.raises(ConfigError, match="does not exist"):
        ScriptedOracle.from_file(tmp_path / "none.json")
