"""The floors a material network must beat (issue 13): colour alone, and the most common answer.

* ``colour_nn``: each region takes the material of the training region nearest in its six Lab
  numbers (mean and standard deviation of L, a, b), from the table exported beside
  ``models/material.onnx``.
* ``most_common``: every region takes the most common category's most common training material.

Both give one-hot probabilities, so the pipeline's assignment rule runs on them unchanged.
"""

from __future__ import annotations

import numpy as np

from services.models import OnnxModel
from tmt.vision.regions import region_colours

FLOORS = ("colour_nn", "most_common")


class Floors:
    def __init__(self, model: OnnxModel) -> None:
        spec = model.sidecar["floors"]
        table = np.load(model.path.parent / spec["colour_table"])
        self.colour = table["colour"].astype(np.float32)
        self.material = table["material"].astype(np.int64)
        self.most_common = int(spec["most_common_material"])
        self.n_materials = len(model.sidecar["materials"]["ids"])

    def ids(self, floor: str, rgb: np.ndarray, region_masks: list[np.ndarray]) -> list[int]:
        if not region_masks:
            return []
        if floor == "most_common":
            return [self.most_common] * len(region_masks)
        stats = region_colours(rgb, np.stack(region_masks))  # as the descriptors' colour columns
        d = (self.colour**2).sum(1)[None, :] - 2.0 * stats @ self.colour.T
        return self.material[d.argmin(1)].tolist()

    def probs(self, floor: str, rgb: np.ndarray, region_masks: list[np.ndarray]) -> np.ndarray:
        out = np.zeros((len(region_masks), self.n_materials), np.float32)
        out[np.arange(len(region_masks)), self.ids(floor, rgb, region_masks)] = 1.0
        return out
