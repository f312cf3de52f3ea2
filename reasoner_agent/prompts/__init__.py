"""The prompts of ORACLE-Grasp, as data.

``default.json`` holds the paper's Scene Context Prompt and Grasp Region
Prompt verbatim (Table "prompts"), plus one sentence that states the
numbering of the drawn cells, and the ablation variants: without the brief
explanation ("w/o BE": the GRP asks for GRID_CELL only) and without the
scene context ("w/o SCP"). A replacement file (``--prompts FILE.json``) is a
JSON object with any of the same keys; keys it leaves out keep the defaults,
keys starting with ``_`` are comments.

Placeholders: ``{context}`` (the SCP reply) and ``{numbering}`` in the GRP
templates; ``{columns}``, ``{rows}``, ``{last_cell}`` in ``numbering``.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass, fields, replace
from pathlib import Path

from shared.errors import ConfigError

DEFAULT_FILE = Path(__file__).with_name("default.json")
_GRP_KEYS = ("grasp_region", "grasp_region_no_explanation", "grasp_region_no_context",
             "grasp_region_no_context_no_explanation")
_WITH_CONTEXT = ("grasp_region", "grasp_region_no_explanation")


@dataclass(frozen=True, kw_only=True)
class Prompts:
    """One prompt set. Build with :func:`load_prompts`; fill with :meth:`grp`."""

    scene_context: str
    grasp_region: str
    grasp_region_no_explanation: str
    grasp_region_no_context: str
    grasp_region_no_context_no_explanation: str
    numbering: str

    def __post_init__(self) -> None:
        for key in _GRP_KEYS:
            _check_template(key, getattr(self, key), context="{context}", numbering="N")
            if key in _WITH_CONTEXT and "{context}" not in getattr(self, key):
                raise ConfigError(f"prompt '{key}' must contain {{context}} (where the SCP reply goes)")
        _check_template("numbering", self.numbering, columns=3, rows=3, last_cell=8)

    def grp(self, *, context: str, cols: int, rows: int, brief_explanation: bool = True,
            scene_context: bool = True) -> str:
        """The Grasp Region Prompt for a ``cols`` × ``rows`` grid."""
        key = ("grasp_region" + ("" if scene_context else "_no_context")
               + ("" if brief_explanation else "_no_explanation"))
        numbering = self.numbering.format(columns=cols, rows=rows, last_cell=cols * rows - 1)
        return getattr(self, key).format(context=context, numbering=numbering)


def _check_template(key: str, template: str, **values) -> None:
    try:
        template.format(**values)
    except (KeyError, IndexError, ValueError) as exc:
        allowed = ", ".join("{" + name + "}" for name in values)
        raise ConfigError(f"prompt '{key}': bad placeholder {exc}; allowed: {allowed} "
                          "(write {{ }} for a literal brace)") from exc


def load_prompts(path: str | Path | None = None) -> Prompts:
    """The default prompt set, or it overridden by the JSON object at ``path``.

    Raises ConfigError when the file is missing, not a JSON object of
    strings, names an unknown key, or uses an unknown placeholder.
    """
    prompts = _default()
    if path is None:
        return prompts
    return replace(prompts, **_read(Path(path)))


@functools.lru_cache(maxsize=1)
def _default() -> Prompts:
    return Prompts(**_read(DEFAULT_FILE))  # frozen: one shared copy


def _read(path: Path) -> dict[str, str]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise ConfigError(f"prompt file {path} does not exist") from exc
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"prompt file {path} is not readable JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"prompt file {path}: expected a JSON object of prompt strings")
    known = [f.name for f in fields(Prompts)]
    out = {}
    for key, value in data.items():
        if key.startswith("_"):
            continue
        if key not in known:
            raise ConfigError(f"prompt file {path}: unknown key '{key}'; known keys: {', '.join(known)}")
        if not isinstance(value, str):
            raise ConfigError(f"prompt file {path}: '{key}' must be a string")
        out[key] = value
    return out
