"""Bench scenarios: rig files in ``config/`` that run every device on the physics twin.

    scenario_path("soft-holder")  ->  .../config/bench-soft-holder.yaml
"""

from __future__ import annotations

from pathlib import Path

from ..errors import UsageError

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"

SCENARIOS: dict[str, tuple[str, str]] = {
    "bench": ("bench.yaml", "nominal: a calm release (iron holder); every pose method keeps the base"),
    "soft-holder": ("bench-soft-holder.yaml",
                    "aluminium holder: the base drifts up and pitches, the front face leaves both views"),
    "tumble": ("bench-tumble.yaml",
               "held yawed, released yawing on: no face seen by both cameras, none of the right camera's own; only joint holds"),
}


def scenario_path(name: str) -> Path:
    """The rig file of scenario ``name`` (a name above, or a path to a rig file)."""
    if name in SCENARIOS:
        return CONFIG_DIR / SCENARIOS[name][0]
    p = Path(name)
    if p.suffix in (".yaml", ".yml") or p.exists():
        if not p.is_file():
            raise UsageError(f"{name}: scenario file not found; give a rig file or one of: {', '.join(SCENARIOS)}")
        return p
    raise UsageError(f"{name!r}: unknown scenario; valid names: {', '.join(SCENARIOS)} (or a rig file path)")
