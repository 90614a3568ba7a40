"""The shape's projection warped onto the photo's silhouette (PhotoShape's alignment).

At the estimated pose the projection and the photo's object rarely overlap exactly; dense optical flow
between the two masks' signed distance images moves each part's pixels onto the photo, so a part can
read the photo region it covers. The PhotoShape baseline uses it for every part; the pipeline for
the parts whose label the translated segmentation lacks.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage


def _distance_image(mask: np.ndarray) -> np.ndarray:
    """A smooth image of a mask for optical flow: the signed distance to its edge, scaled to uint8."""
    inside = ndimage.distance_transform_edt(mask)
    outside = ndimage.distance_transform_edt(~mask)
    signed = np.clip(inside - outside, -32, 32)
    return ((signed + 32) * (255 / 64)).astype(np.uint8)


def align_parts(projection_parts: np.ndarray, photo_mask: np.ndarray) -> np.ndarray:
    """Warp the projection's part-index map (-1 = background) onto the photo's silhouette.

    Flow from the photo's distance image to the projection's says, for each photo pixel, where its
    match lies in the projection; photo pixels that land on background take the nearest part.
    """
    a = _distance_image(photo_mask)
    b = _distance_image(projection_parts >= 0)
    flow = cv2.calcOpticalFlowFarneback(a, b, None, 0.5, 4, 21, 5, 7, 1.5, 0)
    h, w = photo_mask.shape
    grid_x, grid_y = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    warped = cv2.remap(
        projection_parts.astype(np.float32),
        grid_x + flow[..., 0],
        grid_y + flow[..., 1],
        interpolation=cv2.INTER_NEAREST,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=-1,
    ).astype(np.int64)
    if (warped >= 0).any():
        _, (iy, ix) = ndimage.distance_transform_edt(warped < 0, return_indices=True)
        warped = warped[iy, ix]
    return np.where(photo_mask, warped, -1)
