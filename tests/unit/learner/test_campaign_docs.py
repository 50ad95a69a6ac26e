"""docs/campaign.md documents every configuration key and every store table."""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel

from learner.config import CampaignConfig
from learner.store import TABLES

DOC = (Path(__file__).resolve().parents[3] / "docs" / "campaign.md").read_text()


def keys(model: type[BaseModel], prefix: str = "") -> list[str]:
    found = []
    for name, field in model.model_fields.items():
        annotation = field.annotation
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            found += keys(annotation, f"{prefix}{name}.")
        else:
            found.append(f"{prefix}{name}")
    return found


def test___every_config_key___is_documented() -> None:
    missing = [
        key for key in keys(CampaignConfig) if key.split(".")[-1] not in DOC or key.split(".")[0] not in DOC
    ]
    assert not missing


def test___every_store_table___is_documented() -> None:
    assert all(f"**{table}**" in DOC for table in TABLES)
