"""Masks are registered components: the paper's full-image baseline, the alpha-validity mask, the
authors' per-step block selection, and a mask added without touching the refiner."""

from dataclasses import dataclass

import pytest
import torch

from lsgsfw.testing import MockRenderer
from lsgsfw.testing.contracts.refiner import plane_refine_case
from lsgsfw_plugins.refine_laplacian.config import LaplacianRefinerConfig
from lsgsfw_plugins.refine_laplacian.masks import MASKS, FullImageMask, PixelMask, PixelWeights
from lsgsfw_plugins.refine_laplacian.masks.authors_variance import AuthorsVarianceMask, AuthorsVarianceMaskConfig, block_grid
from lsgsfw_plugins.refine_laplacian.refiner import LaplacianRefiner


def first_loss(refiner, query, case, renderer):
    return float(refiner.refine(query, case.camera, case.init_cam_from_world, None, renderer).loss_history[0])


def test_mask_none_uses_every_pixel_as_rendered():
    """The paper's full-image baseline: background pixels (alpha 0) count, nothing is standardised."""
    renderer = MockRenderer(extent=1.0)  # the map ends inside the view
    case = plane_refine_case(renderer)
    darker = (0.7 * case.query + 0.05).clamp(0, 1)  # standardisation would hide this change
    refiner = LaplacianRefiner(LaplacianRefinerConfig(iterations=1, pyramid_levels=1, level_split=[], mask="none"))
    result = refiner.refine(darker, case.camera, case.init_cam_from_world, None, renderer)
    start = renderer.render(None, case.camera, case.init_cam_from_world.float())
    assert float((start.alpha < 0.5).float().mean()) > 0.05  # there is background to drop, and it is not dropped
    assert result.diagnostics["levels"][0]["mask_fraction"] == 1.0
    plain_l1 = float((start.rgb - darker).abs().mean())
    assert result.loss_history[0].item() == pytest.approx(plain_l1, rel=1e-5)
    assert isinstance(refiner.mask, FullImageMask) and not refiner.mask.standardize


def test_alpha_valid_drops_the_background_and_standardises():
    renderer = MockRenderer(extent=1.0)
    case = plane_refine_case(renderer)
    refiner = LaplacianRefiner(LaplacianRefinerConfig(iterations=1, pyramid_levels=1, level_split=[], mask="alpha_valid"))
    level = refiner.refine(case.query, case.camera, case.init_cam_from_world, None, renderer).diagnostics["levels"][0]
    assert level["mask_fraction"] == pytest.approx(level["valid_fraction"]) and level["mask_fraction"] < 0.95
    assert refiner.mask.standardize


@dataclass
class CentreConfig:
    name: str = "test_centre"
    share: float = 0.5  # side of the kept centre square, as a share of the image side


class CentreMask(PixelMask):
    def __init__(self, cfg):
        self.cfg = cfg

    def select(self, rgb, alpha):
        h, w = alpha.shape
        mask = torch.zeros(h, w, dtype=rgb.dtype)
        dh, dw = int(h * (1 - self.cfg.share) / 2), int(w * (1 - self.cfg.share) / 2)
        mask[dh:h - dh, dw:w - dw] = 1.0
        return PixelWeights(mask / mask.sum()), {"mask_fraction": float((mask > 0).float().mean())}


@pytest.fixture
def centre_mask():
    MASKS.add(CentreConfig, CentreMask)
    yield
    MASKS.remove("test_centre")


def test_a_new_mask_is_one_registration(centre_mask):
    case = plane_refine_case()
    cfg = LaplacianRefinerConfig(iterations=1, pyramid_levels=1, level_split=[], mask={"name": "test_centre", "share": 0.5})
    refiner = LaplacianRefiner(cfg)
    assert isinstance(refiner.mask, CentreMask) and refiner.mask.cfg.share == 0.5
    result = refiner.refine(case.query, case.camera, case.init_cam_from_world, None, MockRenderer())
    assert result.diagnostics["levels"][0]["mask_fraction"] == pytest.approx(0.25, abs=0.02)
    start = MockRenderer().render(None, case.camera, case.init_cam_from_world.float()).rgb
    centre = (start - case.query).abs().mean(-1)[12:36, 16:48]
    assert result.loss_history[0].item() == pytest.approx(float(centre.mean()), rel=1e-5)


def test_an_unknown_mask_lists_the_registered_ones():
    with pytest.raises(ValueError, match="refiner.mask must be one of laplacian, none, authors_variance, alpha_valid"):
        LaplacianRefiner(LaplacianRefinerConfig(mask="sobel"))


def textured_blocks(blocks, seed=0, size=40):
    """A flat grey image with random texture in the given 10x10-grid block indices."""
    image = torch.full((size, size, 3), 0.5)
    grid = block_grid(size, size, 10)
    g = torch.Generator().manual_seed(seed)
    for index in blocks:
        top, bottom, left, right = grid[index]
        image[top:bottom, left:right] = torch.rand(bottom - top, right - left, 3, generator=g)
    return image


def test_authors_mask_selects_its_blocks_again_at_every_step():
    mask = AuthorsVarianceMask(AuthorsVarianceMaskConfig())
    weights, info = mask.select(textured_blocks([0, 1, 2]), torch.ones(40, 40))
    assert info["passed_blocks"] == 3 and not info["dropped"]
    first = weights.at(textured_blocks([0, 1, 2]))  # the first step renders the start pose again
    assert torch.allclose(first.sum(), torch.tensor(1.0)) and (first[:4, :12] == 1.0 / 48).all()  # 3 blocks of 16 px, equal weight
    moved = weights.at(textured_blocks([55, 56]))  # a later step: the texture is elsewhere
    grid = block_grid(40, 40, 10)
    top, bottom, left, right = grid[55]
    assert moved[:4, :12].sum() == 0 and torch.allclose(moved[top:bottom, left:right], torch.full((4, 4), 1.0 / 32))


def test_authors_mask_blocks_weigh_the_same_whatever_their_size():
    """Blocks of the last row / column are larger (the remainder); the mean of per-block L1 still counts each once."""
    mask = AuthorsVarianceMask(AuthorsVarianceMaskConfig())
    image = torch.full((45, 45, 3), 0.5)
    image[:4, :4] = torch.rand(4, 4, 3, generator=torch.Generator().manual_seed(0))  # first block: 4 x 4
    image[36:, 36:] = torch.rand(9, 9, 3, generator=torch.Generator().manual_seed(1))  # last block: 9 x 9
    weights = mask.select(image, torch.ones(45, 45))[0].at(image)
    assert torch.allclose(weights[:4, :4].sum(), torch.tensor(0.5)) and torch.allclose(weights[36:, 36:].sum(), torch.tensor(0.5))


def test_a_dropped_authors_mask_is_the_full_image_from_the_second_step():
    mask = AuthorsVarianceMask(AuthorsVarianceMaskConfig())
    image = textured_blocks(range(60))
    weights, info = mask.select(image, torch.ones(40, 40))
    assert info["dropped"]
    assert (weights.at(image) == 0).any()  # the first step keeps the passing blocks
    assert torch.allclose(weights.at(textured_blocks([0])), torch.full((40, 40), 1.0 / 1600))
