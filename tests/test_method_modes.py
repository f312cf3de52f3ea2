"""``--method paper|refined``: the option on the wire, in the CLIs, and what
each mode runs (the paper's method stays the default and has no refinements)."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest

from reasoner_agent.method.config import MethodConfig, refinements_of
from reasoner_agent.method.pipeline import predict_grasp
from reasoner_agent.oracle_flags import refinements_from
from reasoner_agent.oracles.fakes.scripted import ScriptedOracle
from reasoner_agent.predict import build_parser
from shared import codec
from shared.clients.evaluate import variants
from shared.errors import ConfigError, SchemaError
from shared.messages import REFINEMENTS, GraspOptions, GraspRequest, Header


def test_paper_is_the_default_and_has_no_refinements():
    assert refinements_of(GraspOptions(), MethodConfig()) == frozenset()
    assert refinements_of(GraspOptions(method="refined"), MethodConfig()) == frozenset(REFINEMENTS)
    # A request that names no method gets the predictor's own.
    assert refinements_of(GraspOptions(), MethodConfig(method="refined")) == frozenset(REFINEMENTS)
    assert refinements_of(GraspOptions(method="paper"), MethodConfig(method="refined")) == frozenset()
    some = GraspOptions(method="refined", refinements=["cell_weights"])
    assert refinements_of(some, MethodConfig()) == {"cell_weights"}


@pytest.mark.parametrize("kwargs,field", [
    (dict(method="best"), "method"),
    (dict(method="refined", refinements=["magic"]), "refinements"),
    (dict(method="paper", refinements=["cell_weights"]), "refinements"),
])
def test_bad_method_options_are_refused(kwargs, field):
    with pytest.raises(ValueError, match=field):
        GraspOptions(**kwargs)


def test_refinements_without_a_method_on_a_paper_predictor_fail_clearly():
    with pytest.raises(ConfigError, match="refined"):
        refinements_of(GraspOptions(refinements=["cell_weights"]), MethodConfig())


def test_the_method_travels_in_a_request_and_a_bad_one_is_a_schema_error():
    req = GraspRequest(header=Header(), request_id="r", camera="overhead",
                       options=GraspOptions(method="refined", refinements=["surface_axis"]))
    back = codec.decode(codec.encode(req), GraspRequest)
    assert back.options.method == "refined" and back.options.refinements == ["surface_axis"]
    body = msgpack.unpackb(codec.encode(req))
    body["options"]["method"] = "magic"
    with pytest.raises(SchemaError) as err:
        codec.decode(msgpack.packb(body), GraspRequest)
    assert err.value.field == "options.method"


def test_predict_flags():
    args = build_parser().parse_args(["--rgb", "x.png", "--method", "refined", "--without", "surface_axis"])
    assert args.method == "refined" and "surface_axis" not in refinements_from(args)
    with pytest.raises(ConfigError, match="--method refined"):
        refinements_from(build_parser().parse_args(["--rgb", "x.png", "--without", "surface_axis"]))
    with pytest.raises(ConfigError, match="unknown"):
        refinements_from(build_parser().parse_args(["--rgb", "x.png", "--method", "refined", "--without", "x"]))
    assert build_parser().parse_args(["--rgb", "x.png"]).method == "paper"


def test_the_result_says_which_method_ran():
    rgb = np.full((120, 160, 3), 90, np.uint8)
    oracle = ScriptedOracle(answers=[4] * 12)
    paper = predict_grasp(rgb, oracle=oracle, options=GraspOptions(scene_context=False))
    refined = predict_grasp(rgb, oracle=ScriptedOracle(answers=[4] * 12),
                            options=GraspOptions(scene_context=False, method="refined"))
    assert (paper.method, paper.refinements) == ("paper", ())
    assert refined.method == "refined" and set(refined.refinements) == set(REFINEMENTS)
    assert refined.to_dict()["method"] == "refined"


def test_eval_variants_carry_the_method_and_ablate_each_refinement():
    paper = variants(True, False, method="paper")
    assert all(o.method == "paper" and o.refinements is None for o in paper.values())
    refined = variants(True, False, method="refined")
    for name in REFINEMENTS:
        assert name not in refined[f"no_{name}"].refinements
        assert refined[f"no_{name}"].method == "refined"
