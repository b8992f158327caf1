"""Image files: RGB order, 8/16 bit, grayscale, errors naming the file."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from lsgsfw.io.errors import FormatError
from lsgsfw.io.images import image_size, read_image, write_image


def _pattern(h: int = 6, w: int = 8) -> torch.Tensor:
    g = torch.Generator().manual_seed(0)
    return torch.rand(h, w, 3, generator=g)


def _smooth(h: int, w: int) -> torch.Tensor:
    """A gradient (JPEG keeps it within a few grey levels)."""
    y, x = torch.meshgrid(torch.linspace(0, 1, h), torch.linspace(0, 1, w), indexing="ij")
    return torch.stack([x, y, (x + y) / 2], -1)


@pytest.mark.parametrize("ext", [".png", ".jpg", ".tif"])
def test_round_trip(tmp_path, ext):
    image = _pattern(16, 24) if ext != ".jpg" else _smooth(16, 24)
    write_image(tmp_path / f"im{ext}", image)
    loaded = read_image(tmp_path / f"im{ext}")
    assert loaded.shape == (16, 24, 3) and loaded.dtype == torch.float32
    atol = 0.5 / 255 + 1e-6 if ext != ".jpg" else 0.06
    torch.testing.assert_close(loaded, image, atol=atol, rtol=0)
    assert image_size(tmp_path / f"im{ext}") == (24, 16)


def test_rgb_order(tmp_path):
    bgr = np.zeros((2, 2, 3), np.uint8)
    bgr[..., 2] = 255  # red in OpenCV's BGR
    cv2.imwrite(str(tmp_path / "red.png"), bgr)
    image = read_image(tmp_path / "red.png")
    assert image[..., 0].min() == 1.0 and image[..., 1:].max() == 0.0


def test_16_bit(tmp_path):
    image = _pattern()
    write_image(tmp_path / "deep.png", image, bit_depth=16)
    assert cv2.imread(str(tmp_path / "deep.png"), cv2.IMREAD_UNCHANGED).dtype == np.uint16
    torch.testing.assert_close(read_image(tmp_path / "deep.png"), image, atol=1e-4, rtol=0)


def test_grayscale_and_alpha(tmp_path):
    gray = (np.arange(12, dtype=np.uint8) * 20).reshape(3, 4)
    cv2.imwrite(str(tmp_path / "gray.png"), gray)
    image = read_image(tmp_path / "gray.png")
    assert image.shape == (3, 4, 3)
    torch.testing.assert_close(image[..., 1], torch.from_numpy(gray / 255.0).float())
    bgra = np.zeros((2, 2, 4), np.uint8)
    bgra[..., 0], bgra[..., 3] = 255, 128  # blue, half transparent
    cv2.imwrite(str(tmp_path / "alpha.png"), bgra)
    assert read_image(tmp_path / "alpha.png")[0, 0].tolist() == [0.0, 0.0, 1.0]


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.png"):
        read_image(tmp_path / "nope.png")


@pytest.mark.parametrize("content", [b"", b"not an image at all"])
def test_unreadable_file(tmp_path, content):
    (tmp_path / "broken.jpg").write_bytes(content)
    with pytest.raises(FormatError, match="broken.jpg: unreadable image"):
        read_image(tmp_path / "broken.jpg")


def test_non_ascii_path(tmp_path):
    write_image(tmp_path / "bildé" / "ü.png", _pattern())
    assert read_image(tmp_path / "bildé" / "ü.png").shape == (6, 8, 3)
