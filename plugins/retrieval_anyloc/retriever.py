"""AnyLocRetriever: dense descriptors -> VLAD/GeM -> cosine top-k, with an augmented database."""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any, Sequence

import torch

from lsgsfw.interfaces import Renderer, Retriever
from lsgsfw.types import GaussianScene, RetrievalHit, View

from .aggregation import gem, vlad
from .augmentation import midpoint_views, render_image
from .backbone import DenseBackbone, make_backbone
from .cache import DescriptorCache, cache_key, scene_fingerprint, tensor_digest, views_fingerprint
from .search import DescriptorIndex
from .vocabulary import kmeans_cosine, load_vocabulary

log = logging.getLogger(__name__)

AGGREGATIONS = ("vlad", "gem")
#: local descriptors of the database kept in memory between the vocabulary pass and
#: the VLAD pass; above this the images are described a second time instead
LOCAL_DESCRIPTOR_BUDGET_BYTES = 1 << 30


class AnyLocRetriever(Retriever):
    """Phase-1 retriever of LSGS-Loc following AnyLoc (see the plugin's config for the settings).

    ``build`` describes the real database views and, with ``db_augmentation``, views rendered at
    the midpoints of consecutive database poses; ``retrieve`` ranks each source separately and
    returns up to ``top_k`` real hits followed by up to ``top_k`` rendered hits.
    """

    def __init__(self, cfg: Any, backbone: DenseBackbone | None = None) -> None:
        if cfg.aggregation not in AGGREGATIONS:
            raise ValueError(f"unknown retriever.aggregation {cfg.aggregation!r}; choose vlad or gem")
        if cfg.top_k < 1:
            raise ValueError(f"retriever.top_k must be >= 1, got {cfg.top_k}")
        bad = sorted(set(cfg.query_rotations) - {0, 90, 180, 270})
        if bad or not list(cfg.query_rotations):
            raise ValueError(f"retriever.query_rotations must be a non-empty subset of [0, 90, 180, 270], got {list(cfg.query_rotations)}")
        self.cfg = cfg
        self.backbone = backbone if backbone is not None else make_backbone(cfg)
        self.vocabulary: torch.Tensor | None = None  # [C, D] for VLAD
        self.views: dict[str, list[View]] = {"real": [], "rendered": []}
        self.indexes: dict[str, DescriptorIndex] = {}
        self.stats: dict[str, Any] = {}
        self._rerank_features: dict[str, tuple[Any, Any]] = {}  # database view name -> RootSIFT (computed on first use)

    # ----------------------------------------------------------------------------- description
    def aggregate(self, local: torch.Tensor) -> torch.Tensor:
        """Global descriptor ``[G]`` (unit norm, or zero for an image without features) of ``[N, D]``."""
        if self.cfg.aggregation == "gem":
            return gem(local.float(), p=self.cfg.gem_p)
        if self.vocabulary is None:
            raise RuntimeError("the retriever has no VLAD vocabulary: call build() first")
        return vlad(local.float(), self.vocabulary)

    def describe(self, image: torch.Tensor) -> torch.Tensor:
        """Global descriptor ``[G]`` of an image ``[H, W, 3]``."""
        return self.aggregate(self.backbone.describe(image))

    def _description_camera(self, view: View):
        """The camera of a rendered view at the size the backbone resizes images to anyway."""
        long_side = max(view.camera.width, view.camera.height)
        size = self.cfg.image_size
        return view.camera if size <= 0 or size >= long_side else view.camera.scaled(size / long_side)

    # ----------------------------------------------------------------------------- build
    def build(
        self,
        database: Sequence[View],
        scene: GaussianScene | None = None,
        renderer: Renderer | None = None,
        cache_dir: Path | None = None,
    ) -> None:
        real = [v for v in database if v.source == "real"]
        if not real:
            raise ValueError("the retrieval database has no real views")
        if self.cfg.db_augmentation and (scene is None or renderer is None):
            raise ValueError(
                "retriever.db_augmentation=true renders extra database views: build() needs the scene and a "
                "renderer (or set retriever.db_augmentation=false)"
            )
        self._rerank_features = {}
        cache = DescriptorCache(cache_dir if self.cfg.cache else None)
        settings = {"backbone": self.backbone.settings(), "aggregation": self.cfg.aggregation}
        if self.cfg.aggregation == "gem":
            settings["gem_p"] = float(self.cfg.gem_p)
        real_fingerprint = views_fingerprint(real)
        locals_in_memory = self._build_vocabulary(real, real_fingerprint, cache, settings)
        if self.vocabulary is not None:
            settings["vocabulary"] = tensor_digest(self.vocabulary.float())

        real_key = cache_key(settings=settings, views=real_fingerprint)
        real_descriptors = self._cached_descriptors(
            cache, "real", real_key, lambda: self._describe_views(real, locals_in_memory)
        )
        self.views = {"real": list(real), "rendered": []}
        self.indexes = {"real": DescriptorIndex(real_descriptors, self.cfg.search_backend)}

        if self.cfg.db_augmentation:
            rendered = midpoint_views(real, scene, renderer)
            renderer_id = f"{type(renderer).__module__}.{type(renderer).__qualname__}:{getattr(renderer, 'cfg', None)!r}"
            rendered_key = cache_key(
                settings=settings, views=views_fingerprint(rendered), scene=scene_fingerprint(scene),
                renderer=renderer_id, description_size=self.cfg.image_size,
            )
            rendered_descriptors = self._cached_descriptors(
                cache, "rendered", rendered_key, lambda: self._describe_rendered(rendered, scene, renderer)
            )
            self.views["rendered"] = rendered
            self.indexes["rendered"] = DescriptorIndex(rendered_descriptors, self.cfg.search_backend)
        self.stats.update({"num_real": len(real), "num_rendered": len(self.views["rendered"])})

    def _build_vocabulary(
        self, real: list[View], fingerprint: list[Any], cache: DescriptorCache, settings: dict[str, Any]
    ) -> list[torch.Tensor] | None:
        """Set ``self.vocabulary``; returns the real views' local descriptors if it computed them."""
        self.vocabulary = None
        if self.cfg.aggregation != "vlad":
            return None
        if self.cfg.vocabulary_path:
            path = Path(self.cfg.vocabulary_path).expanduser()
            self.vocabulary = load_vocabulary(path, expected_dim=self.backbone.dim)
            self.stats["vocabulary"] = str(path)
            return None
        key = cache_key(
            backbone=settings["backbone"], views=fingerprint, num_clusters=self.cfg.num_clusters,
            iterations=self.cfg.kmeans_iterations, max_descriptors=self.cfg.kmeans_max_descriptors, seed=self.cfg.seed,
        )
        cached = cache.load("vocabulary", key)
        if cached is not None:
            self.vocabulary = cached["centers"]
            self.stats["vocabulary"] = "cache"
            return None
        locals_in_memory: list[torch.Tensor] | None = []
        samples = []
        per_image = max(1, math.ceil(self.cfg.kmeans_max_descriptors / len(real)))
        generator = torch.Generator().manual_seed(self.cfg.seed)
        used_bytes = 0
        for view in real:
            local = self.backbone.describe(_load(view))  # [N, D]
            pick = torch.randperm(len(local), generator=generator)[:per_image]
            samples.append(local[pick])
            if locals_in_memory is not None:
                used_bytes += local.numel() * local.element_size()
                if used_bytes > LOCAL_DESCRIPTOR_BUDGET_BYTES:
                    locals_in_memory = None  # too many: describe again in the VLAD pass
                else:
                    locals_in_memory.append(local)
        self.vocabulary = kmeans_cosine(torch.cat(samples), self.cfg.num_clusters, self.cfg.kmeans_iterations, self.cfg.seed)
        cache.save("vocabulary", key, {"centers": self.vocabulary})
        self.stats["vocabulary"] = "kmeans"
        return locals_in_memory

    def _cached_descriptors(self, cache: DescriptorCache, kind: str, key: str, compute) -> torch.Tensor:
        cached = cache.load(kind, key)
        if cached is not None:
            self.stats[f"{kind}_descriptors"] = "cache"
            return cached["descriptors"]
        descriptors = compute()
        cache.save(kind, key, {"descriptors": descriptors})
        self.stats[f"{kind}_descriptors"] = "computed"
        return descriptors

    def _describe_views(self, views: list[View], locals_in_memory: list[torch.Tensor] | None) -> torch.Tensor:
        """``[M, G]`` global descriptors of ``views`` (reusing local descriptors when given)."""
        if locals_in_memory is not None and len(locals_in_memory) == len(views):
            return torch.stack([self.aggregate(local) for local in locals_in_memory])
        return torch.stack([self.describe(_load(view)) for view in views])

    def _describe_rendered(self, views: list[View], scene: GaussianScene, renderer: Renderer) -> torch.Tensor:
        """``[M, G]`` descriptors of rendered views, rendered at the description size (not full size)."""
        out = []
        for view in views:
            image = render_image(renderer, scene, self._description_camera(view), view.cam_from_world)
            out.append(self.describe(image))
        return torch.stack(out)

    # ----------------------------------------------------------------------------- retrieve
    def retrieve(self, query: torch.Tensor) -> list[RetrievalHit]:
        if not self.indexes:
            raise RuntimeError("AnyLocRetriever.retrieve() called before build()")
        # An in-plane turn of the query stands for a database view flown at another heading
        # (nadir surveys fly neighbouring strips in opposite directions); dense descriptors are not
        # rotation invariant, so each turn is described and a view scores its best turn.
        descriptors = [self.describe(torch.rot90(query, k=angle // 90, dims=(0, 1))) for angle in self.cfg.query_rotations]
        if self.cfg.rerank_candidates <= self.cfg.top_k:
            return self.search(torch.stack(descriptors))
        return self._rerank(query, self.search(torch.stack(descriptors), k=self.cfg.rerank_candidates))

    def _rerank(self, query: torch.Tensor, hits: list[RetrievalHit]) -> list[RetrievalHit]:
        """The real hits re-ordered by verified matches with the query (ties: global score), cut to top_k;
        rendered hits keep their order (they are rendered at build time only for description)."""
        from .rerank import rootsift_features, verified_matches

        query_features = rootsift_features(query, self.cfg.rerank_max_keypoints)
        real = [hit for hit in hits if hit.source == "real"]
        for hit in real:
            if hit.view.name not in self._rerank_features:
                self._rerank_features[hit.view.name] = rootsift_features(_load(hit.view), self.cfg.rerank_max_keypoints)
        inliers = {hit.view.name: verified_matches(query_features, self._rerank_features[hit.view.name]) for hit in real}
        # A re-ranked hit scores its verified matches; the global cosine similarity (in [-1, 1]) adds
        # less than one match, so it only breaks ties, and higher still means better.
        rescored = sorted(((inliers[hit.view.name] + 0.25 * (hit.score + 1.0), hit) for hit in real), key=lambda pair: -pair[0])
        rendered = [hit for hit in hits if hit.source != "real"][: self.cfg.top_k]
        self.stats["last_rerank_inliers"] = inliers
        return [RetrievalHit(hit.view, score, rank) for rank, (score, hit) in enumerate(rescored[: self.cfg.top_k])] + rendered

    def search(self, descriptor: torch.Tensor, k: int | None = None) -> list[RetrievalHit]:
        """Hits for global descriptors ``[G]`` or ``[R, G]`` (a view scores its best row): real top-k,
        then rendered top-k (each best first); ``k`` defaults to ``top_k``."""
        k = k or self.cfg.top_k
        hits: list[RetrievalHit] = []
        rows = descriptor.reshape(-1, descriptor.shape[-1])  # [R, G]
        for source in ("real", "rendered"):
            index = self.indexes.get(source)
            if index is None or len(index) == 0:
                continue
            best: dict[int, float] = {}
            for row in rows:
                scores, indices = index.search(row, k)
                for score, i in zip(scores.tolist(), indices.tolist()):
                    best[int(i)] = max(best.get(int(i), -math.inf), float(score))
            ranked = sorted(best.items(), key=lambda item: (-item[1], item[0]))[:k]
            views = self.views[source]
            hits.extend(RetrievalHit(views[i], score, rank) for rank, (i, score) in enumerate(ranked))
        return hits


def _load(view: View) -> torch.Tensor:
    image = view.load_image()
    if image.ndim != 3 or image.shape[-1] != 3:
        raise ValueError(f"database view {view.name!r}: image must be [H, W, 3], got {tuple(image.shape)}")
    return image

