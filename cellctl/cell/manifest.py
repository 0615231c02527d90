"""JOB/manifest.json: per stage the hash of its inputs and parameters, its outputs (with their
sha256 and size), its duration, its key figures and its last error. Written atomically."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from cellctl.errors import CellError
from cellctl.fsio import atomic_write_text

MANIFEST = "manifest.json"


def sha256_file(path: Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


def sha256_json(data: Any) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def load(root: Path) -> dict[str, Any]:
    path = root / MANIFEST
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        return {"version": 1, "stages": {}}
    except (OSError, json.JSONDecodeError) as err:
        raise CellError(f"{path}: unreadable manifest ({err})") from err
    if not isinstance(data, dict) or not isinstance(data.get("stages"), dict):
        raise CellError(f"{path}: not a cellctl job manifest")
    return data


def save(root: Path, data: dict[str, Any]) -> None:
    atomic_write_text(root / MANIFEST, json.dumps(data, indent=1, sort_keys=False, default=str) + "\n")


def outputs_record(root: Path, rels: list[str]) -> dict[str, dict[str, Any]]:
    """{relative path: {sha256, size}} of the outputs that exist."""
    out = {}
    for rel in rels:
        p = root / rel
        if p.is_file():
            out[rel] = {"sha256": sha256_file(p), "size": p.stat().st_size}
    return out


def outputs_intact(root: Path, record: dict[str, dict[str, Any]]) -> bool:
    """Every recorded output still there with its size (a cheap check; hashes are kept for lineage)."""
    for rel, info in record.items():
        p = root / rel
        if not p.is_file() or p.stat().st_size != info.get("size"):
            return False
    return True
