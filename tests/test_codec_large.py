"""The codec's fast paths change nothing on the wire: large byte strings are
joined into exactly the bytes msgpack writes, and the per-class decoding plans
check every element as strictly as the type hints say."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest

from shared import codec
from shared.errors import SchemaError
from shared.messages import ArmState, Header, Image, PickResult, RgbdFrame, SimModel, SimState
from tests.helpers.samples import all_messages, rgbd_frame


def _large_messages() -> list:
    big = bytes(range(256)) * 300  # 76.8 kB: over the codec's large-bytes threshold
    return [
        rgbd_frame(640, 480),
        SimState(header=Header(seq=1), world="w", model_id="m", qpos=np.arange(20_000.0)),
        # Map and array headers of every width around large bytes: 20 assets (map 16),
        # 20 cameras (array 16), 70 000 library names (array 32).
        SimModel(header=Header(), world="w", model_id="m", mjcf="<mujoco/>",
                 assets={f"a{i}": big if i == 7 else b"x" for i in range(20)},
                 cameras=[f"c{i}" for i in range(20)], library=[str(i) for i in range(70_000)]),
    ]


@pytest.mark.parametrize("msg", all_messages() + _large_messages(),
                         ids=lambda m: type(m).__name__)
def test_payload_is_what_msgpack_writes(msg):
    payload = codec.encode(msg)
    # msgpack writes every value in its smallest form, so re-packing what it reads gives its own bytes.
    assert msgpack.packb(msgpack.unpackb(payload, raw=False), use_bin_type=True) == payload
    assert codec.decode(payload, type(msg)).header == msg.header


def test_any_buffer_decodes_like_bytes():
    payload = codec.encode(rgbd_frame())
    for buffer in (bytearray(payload), memoryview(payload)):
        frame = codec.decode(buffer, RgbdFrame)
        assert frame.rgb.data == rgbd_frame().rgb.data and isinstance(frame.rgb.data, bytes)


def _body(msg) -> dict:
    return msgpack.unpackb(codec.encode(msg), raw=False)


def _decode_body(body: dict, cls):
    return codec.decode(msgpack.packb(body, use_bin_type=True), cls)


ARM = ArmState(header=Header(), arm="panda", q=(0.0,) * 7)


def test_numbers_of_either_kind_become_floats():
    body = _body(rgbd_frame())
    body["T_world_camera"]["p"] = [0, 1, 2.5]  # ints where floats are declared
    body["intrinsics"]["fx"] = 500
    frame = _decode_body(body, RgbdFrame)
    assert frame.T_world_camera.p == (0.0, 1.0, 2.5) and all(type(x) is float for x in frame.T_world_camera.p)
    assert type(frame.intrinsics.fx) is float
    arm = _body(ARM)
    arm["q"] = [0, 0.5, 1, 0, 0, 0, 0]
    assert _decode_body(arm, ArmState).q == (0.0, 0.5, 1.0, 0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("cls, msg, path, value, field, expected", [
    (RgbdFrame, rgbd_frame(), "T_world_camera.p", [0.0, True, 1.0], "T_world_camera.p[1]", "a finite number"),
    (RgbdFrame, rgbd_frame(), "T_world_camera.p", [0.0, "x", 1.0], "T_world_camera.p[1]", "a finite number"),
    (RgbdFrame, rgbd_frame(), "T_world_camera.p", [0.0, 1.0], "T_world_camera.p", "3 values"),
    (RgbdFrame, rgbd_frame(), "header.seq", True, "header.seq", "an int"),
    (RgbdFrame, rgbd_frame(), "header.seq", 1.5, "header.seq", "an int"),
    (ArmState, ARM, "q", [0.0] * 6 + [None], "q[6]", "a finite number"),
    (ArmState, ARM, "q", "0000000", "q", "an array"),
    (SimModel, SimModel(header=Header(), world="w", model_id="m", mjcf="x"), "cameras", ["a", 3],
     "cameras[1]", "a string"),
    (SimModel, SimModel(header=Header(), world="w", model_id="m", mjcf="x"), "assets", {"a": "text"},
     "assets.a", "bytes"),
    (PickResult, PickResult(header=Header(), arm="a", status="failed"), "timings_s", {"plan": "fast"},
     "timings_s.plan", "a finite number"),
])
def test_every_element_is_checked(cls, msg, path, value, field, expected):
    body = _body(msg)
    node, *rest = path.split(".")
    if rest:
        body[node][rest[0]] = value
    else:
        body[node] = value
    with pytest.raises(SchemaError) as err:
        _decode_body(body, cls)
    assert err.value.field == field and expected in str(err.value)


def test_a_missing_optional_image_is_none_and_a_wrong_one_is_refused():
    body = _body(rgbd_frame())
    del body["depth"]
    assert _decode_body(body, RgbdFrame).depth is None
    body["depth"] = {"encoding": "depth_f32_m", "width": 64, "height": 48, "data": b"short"}
    with pytest.raises(SchemaError) as err:
        _decode_body(body, RgbdFrame)
    assert err.value.field == "depth.data"


def test_image_of_a_bytearray_still_encodes():
    image = Image(encoding="rgb8", width=256, height=100, data=bytearray(256 * 100 * 3))
    frame = RgbdFrame(header=Header(), camera="c", rgb=image, intrinsics=rgbd_frame().intrinsics)
    assert codec.decode(codec.encode(frame), RgbdFrame).rgb.data == bytes(image.data)
