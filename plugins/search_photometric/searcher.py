"""The two Searcher components of this plugin: the paper's search and the released code's."""

from __future__ import annotations

import time
from typing import Any, Callable

import torch

from lsgsfw.interfaces import Renderer, Searcher
from lsgsfw.plugin.schema import to_schema
from lsgsfw.types import GaussianScene, SearchProblem, SearchResult

from .authors_search import authors_search
from .config import AuthorsReprojectionSearchConfig, PhotometricSearchConfig
from .paper_search import paper_search


class _AnchorRaySearcher(Searcher):
    """Finds the camera centre on a ray through the anchor by comparing with the query; checks the
    problem and the result, times the search."""

    schema: type
    run: Callable[[Any, SearchProblem, GaussianScene, Renderer], SearchResult]

    def __init__(self, cfg: Any = None) -> None:
        self.cfg = to_schema(self.schema, cfg)
        if self.cfg.search_long_side < 0 or not 0.0 < self.cfg.search_scale <= 1.0:
            raise ValueError(f"searcher.search_scale must be in (0, 1] and searcher.search_long_side >= 0, got "
                             f"{self.cfg.search_scale}, {self.cfg.search_long_side}")

    def search(self, problem: SearchProblem, scene: GaussianScene, renderer: Renderer) -> SearchResult:
        if not problem.anchor_depth > 0 or not torch.isfinite(problem.anchor_world).all():
            raise ValueError(f"search problem has an invalid anchor (depth {problem.anchor_depth}, P {problem.anchor_world.tolist()})")
        start = time.perf_counter()
        result = type(self).run(self.cfg, problem, scene, renderer)
        if not torch.isfinite(result.cam_from_world).all() or result.loss != result.loss:
            raise RuntimeError(f"searcher={self.cfg.name} produced a non-finite pose or loss (renderer output not finite?)")
        result.diagnostics["seconds"] = time.perf_counter() - start
        return result


class PhotometricSearcher(_AnchorRaySearcher):
    """The paper's 1D search (``searcher=photometric``, :func:`.paper_search.paper_search`)."""

    schema = PhotometricSearchConfig
    run = staticmethod(paper_search)

    def __init__(self, cfg: Any = None) -> None:
        super().__init__(cfg)
        if self.cfg.num_steps < 1:
            raise ValueError(f"searcher.num_steps must be >= 1, got {self.cfg.num_steps}")
        if not self.cfg.gamma_max > self.cfg.gamma_min > 0:
            raise ValueError(f"searcher needs 0 < gamma_min < gamma_max, got {self.cfg.gamma_min}, {self.cfg.gamma_max}")


class AuthorsReprojectionSearcher(_AnchorRaySearcher):
    """The released code's search (``searcher=authors_reprojection``, :func:`.authors_search.authors_search`)."""

    schema = AuthorsReprojectionSearchConfig
    run = staticmethod(authors_search)

    def __init__(self, cfg: Any = None) -> None:
        super().__init__(cfg)
        if self.cfg.num_candidates < 2 or not self.cfg.max_factor > self.cfg.min_factor > 0:
            raise ValueError(f"searcher.num_candidates must be >= 2 and 0 < min_factor < max_factor, got "
                             f"{self.cfg.num_candidates}, {self.cfg.min_factor}, {self.cfg.max_factor}")
