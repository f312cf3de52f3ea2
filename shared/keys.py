"""Key expressions of the wire contract, built from the prefix (default ``oracle``).

One place builds every key so that a changed ``--prefix`` moves the whole cell.
"""

from __future__ import annotations

from dataclasses import dataclass

DEFAULT_PREFIX = "oracle"
_FORBIDDEN = set("*$?#/ ")


def _segment(name: str, what: str) -> str:
    if not name or _FORBIDDEN & set(name):
        raise ValueError(f"invalid {what} name {name!r}: use a non-empty name without '/', '*', '$', '?', '#' or spaces")
    return name


@dataclass(frozen=True)
class Keys:
    """All key expressions under one prefix."""

    prefix: str = DEFAULT_PREFIX

    def __post_init__(self) -> None:
        if not self.prefix or self.prefix.startswith("/") or self.prefix.endswith("/") or set("*$?# ") & set(self.prefix):
            raise ValueError(f"invalid prefix {self.prefix!r}: expected e.g. 'oracle' or 'lab/cell1'")

    def camera_rgbd(self, camera: str = "*") -> str:
        return f"{self.prefix}/camera/{camera if camera == '*' else _segment(camera, 'camera')}/rgbd"

    def request(self, camera: str = "*") -> str:
        return f"{self.prefix}/request/{camera if camera == '*' else _segment(camera, 'camera')}"

    def grasp(self, camera: str = "*") -> str:
        return f"{self.prefix}/grasp/{camera if camera == '*' else _segment(camera, 'camera')}"

    def grasp_all(self) -> str:
        return f"{self.prefix}/grasp/**"

    def viz_grasp(self, camera: str = "*") -> str:
        return f"{self.prefix}/viz/{camera if camera == '*' else _segment(camera, 'camera')}/grasp"

    def arm_state(self, arm: str = "*") -> str:
        return self._arm(arm, "state")

    def arm_trajectory(self, arm: str = "*") -> str:
        return self._arm(arm, "trajectory")

    def arm_result(self, arm: str = "*") -> str:
        return self._arm(arm, "result")

    def arm_command(self, arm: str = "*") -> str:
        return self._arm(arm, "command")

    def sim_state(self, world: str = "*") -> str:
        return f"{self.prefix}/sim/{world if world == '*' else _segment(world, 'world')}/state"

    def sim_model(self, world: str = "*") -> str:
        return f"{self.prefix}/sim/{world if world == '*' else _segment(world, 'world')}/model"

    def alive(self, role: str = "*", ident: str = "*") -> str:
        r = role if role == "*" else _segment(role, "role")
        i = ident if ident == "*" else _segment(ident, "agent id")
        return f"{self.prefix}/alive/{r}/{i}"

    def alive_all(self) -> str:
        return f"{self.prefix}/alive/**"

    def everything(self) -> str:
        return f"{self.prefix}/**"

    def camera_of(self, key: str) -> str:
        """The ``{camera}`` segment of a camera, request, grasp or viz key."""
        parts = str(key).split("/")
        base = len(self.prefix.split("/"))
        return parts[base + 1]

    def _arm(self, arm: str, leaf: str) -> str:
        return f"{self.prefix}/arm/{arm if arm == '*' else _segment(arm, 'arm')}/{leaf}"
