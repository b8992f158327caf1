"""Image files (OpenCV): read as ``[H, W, 3]`` float32 RGB in [0, 1], write by extension."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from .errors import FormatError


def read_image(path: str | Path) -> torch.Tensor:
    """``[H, W, 3]`` float32 RGB in [0, 1] from an 8- or 16-bit (or float) image file.

    Grayscale is repeated to 3 channels, an alpha channel is dropped.

    Raises:
        FileNotFoundError: no such file (the message names it).
        FormatError: the file exists but OpenCV cannot decode it.
    """
    import cv2

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: image file not found")
    # imdecode of the bytes: unlike imread it handles non-ASCII paths everywhere
    data = np.fromfile(str(path), dtype=np.uint8)
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if image is None:
        raise FormatError(path, "unreadable image (empty, truncated or not an image format OpenCV decodes)")
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=-1)
    elif image.shape[2] == 1:
        image = np.repeat(image, 3, axis=-1)
    elif image.shape[2] == 4:
        image = image[..., :3]
    elif image.shape[2] != 3:
        raise FormatError(path, f"unsupported number of channels {image.shape[2]}")
    image = image[..., ::-1]  # BGR -> RGB
    if image.dtype == np.uint8:
        scaled = image.astype(np.float32) / 255.0
    elif image.dtype == np.uint16:
        scaled = image.astype(np.float32) / 65535.0
    elif image.dtype in (np.float32, np.float64):
        scaled = np.clip(image.astype(np.float32), 0.0, 1.0)
    else:
        raise FormatError(path, f"unsupported pixel type {image.dtype}")
    return torch.from_numpy(np.ascontiguousarray(scaled))


def write_image(path: str | Path, image: torch.Tensor | np.ndarray, jpeg_quality: int = 95, bit_depth: int = 8) -> None:
    """Write ``[H, W, 3]`` (or ``[H, W]``) float RGB in [0, 1]; the format follows the extension.

    ``bit_depth=16`` writes 16-bit PNG/TIFF. Parent folders are created.
    """
    import cv2

    path = Path(path)
    array = image.detach().cpu().numpy() if isinstance(image, torch.Tensor) else np.asarray(image)
    if array.ndim == 3 and array.shape[2] == 3:
        array = array[..., ::-1]  # RGB -> BGR
    elif array.ndim != 2:
        raise ValueError(f"write_image({path}): expected [H, W, 3] or [H, W], got shape {array.shape}")
    if bit_depth not in (8, 16):
        raise ValueError(f"write_image({path}): bit_depth must be 8 or 16, got {bit_depth}")
    if array.dtype.kind == "f":
        top = 255.0 if bit_depth == 8 else 65535.0
        array = np.round(np.clip(array, 0.0, 1.0) * top).astype(np.uint8 if bit_depth == 8 else np.uint16)
    ext = path.suffix.lower()
    if not ext:
        raise ValueError(f"write_image({path}): no file extension to choose the format")
    params = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)] if ext in (".jpg", ".jpeg") else []
    ok, encoded = cv2.imencode(ext, np.ascontiguousarray(array), params)
    if not ok:
        raise ValueError(f"write_image({path}): OpenCV cannot encode {ext} images of type {array.dtype}")
    path.parent.mkdir(parents=True, exist_ok=True)
    encoded.tofile(str(path))


def image_size(path: str | Path) -> tuple[int, int]:
    """``(width, height)`` of an image file, from its header when Pillow can read it (fast)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: image file not found")
    try:
        from PIL import Image

        with Image.open(path) as im:
            return int(im.size[0]), int(im.size[1])
    except Exception:  # no Pillow or a format only OpenCV reads: decode the whole image
        image = read_image(path)
        return int(image.shape[1]), int(image.shape[0])


__all__ = ["read_image", "write_image", "image_size"]
