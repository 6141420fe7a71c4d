"""Readers shared by the export tests: the map files and the raceline CSV."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from PIL import Image


def read_map(folder: Path, name: str = "four_corners") -> tuple[np.ndarray, dict]:
    meta = yaml.safe_load((folder / f"{name}_map.yaml").read_text(encoding="utf-8"))
    with Image.open(folder / meta["image"]) as im:
        assert im.mode == "L"
        img = np.asarray(im).copy()
    return img, meta


def world_to_pixel(meta: dict, height: int, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """map_server convention: origin is the lower-left corner of the lower-left pixel, row 0 on top."""
    res = meta["resolution"]
    ox, oy = meta["origin"][:2]
    col = np.floor((xy[..., 0] - ox) / res).astype(int)
    row = height - 1 - np.floor((xy[..., 1] - oy) / res).astype(int)
    return row, col


def read_raceline(path: Path) -> np.ndarray:
    return np.loadtxt(path, delimiter=";", skiprows=3)
