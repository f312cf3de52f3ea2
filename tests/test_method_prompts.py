"""The prompt set: the paper's text, the ablation variants, replacement files."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from reasoner_agent.prompts import load_prompts
from shared.errors import ConfigError

PAPER = Path(__file__).resolve().parents[2] / "shared" / "paper" / "oracle-grasp.tex"
SCP_START = "Please provide a short, concise description of the principal object present in the image"


def paper_table() -> str:
    text = PAPER.read_text(encoding="utf-8") if PAPER.exists() else ""
    return re.sub(r"\s+", " ", text.replace("\\_", "_"))


def test_scp_and_grp_are_the_papers_words():
    prompts = load_prompts()
    assert prompts.scene_context.startswith(SCP_START)
    assert prompts.scene_context.endswith("Keep your answer to one sentence.")
    grp = prompts.grp(context="A mug with a handle.", cols=4, rows=3)
    assert grp.startswith("Based on the following image context: A mug with a handle., analyze the provided image")
    for line in ("CONSIDER THE FOLLOWING:", "1. Prioritize areas that resemble handles or have handle-like features.",
                 "2. If no handle is present, select the most stable area.", "OUTPUT FORMAT:",
                 "GRID_CELL: <cell_number>", "EXPLANATION: <brief explanation of your choice>"):
        assert line in grp
    table = paper_table()
    if table:  # the paper beside the repo: compare word for word
        assert prompts.scene_context in table
        for line in prompts.grasp_region.split("\n"):
            for piece in line.split("{context}"):
                if "{numbering}" not in piece:
                    assert piece.strip() in table, piece


def test_grp_states_the_numbering_with_the_grid_filled_in():
    grp = load_prompts().grp(context="x", cols=5, rows=7)
    assert "5 columns and 7 rows" in grp and "from 0 at the top-left" in grp and "up to 34" in grp


def test_ablation_variants():
    prompts = load_prompts()
    no_be = prompts.grp(context="ctx", cols=3, rows=3, brief_explanation=False)
    assert "EXPLANATION" not in no_be and no_be.rstrip().endswith("GRID_CELL: <cell_number>") and "ctx" in no_be
    no_scp = prompts.grp(context="ctx", cols=3, rows=3, scene_context=False)
    assert "ctx" not in no_scp and no_scp.startswith("Analyze the provided image") and "EXPLANATION" in no_scp


def test_a_replacement_file_overrides_some_keys(tmp_path):
    path = tmp_path / "p.json"
    path.write_text(json.dumps({"_note": "mine", "scene_context": "Name the object."}))
    prompts = load_prompts(path)
    assert prompts.scene_context == "Name the object."
    assert prompts.grasp_region == load_prompts().grasp_region


@pytest.mark.parametrize("content, match", [
    ({"scene_contex": "typo"}, "unknown key 'scene_contex'"),
    ({"grasp_region": "no context here {numbering}"}, "must contain {context}"),
    ({"numbering": "{cols} x {rows}"}, "bad placeholder"),
    (["not", "an", "object"], "JSON object"),
])
def test_bad_prompt_files_say_what_is_wrong(tmp_path, content, match):
    path = tmp_path / "p.json"
    path.write_text(json.dumps(content))
    with pytest.raises(ConfigError, match=match):
        load_prompts(path)
    with pytest.raises(ConfigError, match="does not exist"):
        load_prompts(tmp_path / "missing.json")
