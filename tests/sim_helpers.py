"""Shared helpers of the sim tests: the bench rig with settings changed."""

from __future__ import annotations

from pathlib import Path

from jamicbot.rig import Rig, load_rig

CONFIG = Path(__file__).resolve().parents[1] / "config"


def bench_rig(name: str = "bench.yaml", **twin) -> Rig:
    """The bench rig with ``twin`` fields replaced (nested models as dicts of fields)."""
    rig = load_rig(CONFIG / name)
    if not twin:
        return rig
    updates = {}
    for key, value in twin.items():
        cur = getattr(rig.twin, key)
        updates[key] = cur.model_copy(update=value) if isinstance(value, dict) else value
    return rig.model_copy(update={"twin": rig.twin.model_copy(update=updates)})
