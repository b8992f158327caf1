"""Config schema of the AnyLoc retriever (Phase 1)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, Optional


#: keys that moved into the backbone's own config (``retriever/backbone=<name>``)
MOVED_TO_BACKBONE = {
    "sift_bin_sizes": "retriever.backbone.bin_sizes (retriever/backbone=dense_sift)",
    "sift_stride": "retriever.backbone.stride (retriever/backbone=dense_sift)",
    "sift_min_contrast": "retriever.backbone.min_contrast (retriever/backbone=dense_sift)",
    "dinov2_model": "retriever.backbone.model (retriever/backbone=dinov2)",
    "dinov2_layer": "retriever.backbone.layer (retriever/backbone=dinov2)",
    "dinov2_facet": "retriever.backbone.facet (retriever/backbone=dinov2)",
    "dinov2_checkpoint": "retriever.backbone.checkpoint (retriever/backbone=dinov2)",
    "device": "retriever.backbone.device (retriever/backbone=dinov2)",
}


@dataclass
class DenseSiftBackboneConfig:
    """DenseVLAD's features: RootSIFT on a dense grid at several scales (``retriever/backbone=dense_sift``)."""

    name: str = "dense_sift"
    bin_sizes: list[int] = field(default_factory=lambda: [4, 6])  # spatial bin size per scale, pixels
    stride: int = 4  # grid step in pixels
    min_contrast: float = 0.005  # windows with a lower mean gradient magnitude are dropped


@dataclass
class DinoV2BackboneConfig:
    """AnyLoc's features: a DINOv2 layer's facet (``retriever/backbone=dinov2``); needs the official weights."""

    name: str = "dinov2"
    model: str = "vitg"  # vits | vitb | vitl | vitg (patch 14)
    layer: Optional[int] = None  # 0-based block; null: AnyLoc's (vitg 31, vitl 20, vitb/vits 10)
    facet: str = "value"  # value | key | query | token
    checkpoint: Optional[str] = None  # path of dinov2_vit{s,b,l,g}14_pretrain.pth
    device: str = "cpu"  # where the network runs


@dataclass
class AnyLocRetrieverConfig:
    """AnyLoc-style retrieval: dense local descriptors -> VLAD (or GeM) -> cosine top-k.

    The default backbone, ``dense_sift`` (DenseVLAD), needs no weights. ``dinov2`` is AnyLoc's
    backbone and needs an official checkpoint file (``retriever.backbone.checkpoint``).
    """

    moved_keys: ClassVar[dict[str, str]] = MOVED_TO_BACKBONE

    name: str = "anyloc"
    aggregation: str = "vlad"  # vlad | gem
    num_clusters: int = 32  # VLAD vocabulary size
    vocabulary_path: Optional[str] = None  # AnyLoc c_centers.pt [C, D]; null: k-means on the database
    kmeans_iterations: int = 50
    kmeans_max_descriptors: int = 200_000  # subsample of the database's descriptors used by k-means
    gem_p: float = 3.0
    top_k: int = 3  # hits kept per source (real / rendered)
    # In-plane turns (degrees) of the query that are described; a database view scores its best
    # turn. [0]: the paper; [0, 180] finds views of strips flown the other way; [0, 90, 180, 270] any heading.
    query_rotations: list[int] = field(default_factory=lambda: [0])
    # Geometric re-ranking (plugins/retrieval_anyloc/rerank.py): the first `rerank_candidates` real
    # hits of the global search are re-ordered by RootSIFT matches verified by a fundamental
    # matrix, then cut to top_k. <= top_k: off (the paper). 12 on the survey family's dev seeds
    # (benchmarks/retrieval_family.py): a view within half the altitude and 30 deg of the query
    # among the top 3 for 31 of 32 queries of hills / city_low / highrise, against 21 of 32 without.
    rerank_candidates: int = 12
    rerank_max_keypoints: int = 2000
    db_augmentation: bool = True  # render views at midpoints of consecutive database poses
    image_size: int = 320  # long side images are resized to before description; 0 keeps the size
    # the local-feature extractor: a name (retriever.backbone=dinov2) or the node of the config group
    # retriever/backbone (dense_sift | dinov2, schemas below)
    backbone: Any = "dense_sift"
    search_backend: str = "torch"  # torch | faiss | auto (faiss when importable)
    cache: bool = True  # cache database descriptors under the cache_dir given to build()
    seed: int = 0  # k-means initialisation and descriptor subsampling
