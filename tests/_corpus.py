"""The corpus stills (temporary: replaced by the corpus helper's version at merge)."""
from __future__ import annotations
import os
from pathlib import Path


def corpus_stills() -> list[Path]:
    d = Path(os.environ.get("FACEMAP_CORPUS", Path.home() / ".cache" / "facemap" / "corpus"))
    return sorted(p for p in d.glob("*") if p.suffix in (".jpg", ".png"))
