"""Contract tests of the Retriever interface; subclass and provide a ``retriever`` fixture.

```python
class TestMyRetriever(RetrieverContractSuite):
    checks_accuracy = True  # False for a model without trained weights (random init)

    @pytest.fixture
    def retriever(self):
        return MyRetriever()
```

The database is a grid of nadir views of the mock renderer's textured plane (40 units up, so the
texture carries structure); the scene is a tiny Gaussian grid and the renderer the mock renderer
(a retriever that augments the database renders with it). Every suite checks the interface's
promises: hits are :class:`RetrievalHit` of database views or of views with ``source ==
"rendered"`` that carry a pose and a loadable image, ranks are 0-based per source, scores finite
and descending per source, no source returns the same view twice, the query is not modified,
rebuilding is allowed, lazily loaded database images work, hard queries (constant, black, tiny,
odd aspect ratio) do not raise. With ``checks_accuracy`` a query identical to a database image
retrieves that view first, and a query close to a database pose retrieves a nearby view.
"""

from __future__ import annotations

import math

import pytest
import torch

from ..mock_renderer import MockRenderer
from ..scenes import ground_grid_scene, nadir_pose, tiny_camera
from ...geometry import camera_center
from ...interfaces import Retriever
from ...types import RetrievalHit, View

HEIGHT = 40.0
SPACING = 12.0
GRID = (4, 3)  # views along x, y


def _render(renderer: MockRenderer, camera, pose: torch.Tensor) -> torch.Tensor:
    return renderer.render(None, camera, pose).rgb.float()


class RetrieverContractSuite:
    """Subclass with a ``retriever`` fixture (a fresh, unbuilt Retriever; returned, not torn down:
    the suite builds one of them once per test class and keeps it for the tests that only retrieve)."""

    checks_accuracy = True

    # renderer, camera and database are not modified by any test: made once per class
    @pytest.fixture(scope="class")
    @classmethod
    def mock_renderer(cls) -> MockRenderer:
        return MockRenderer()

    @pytest.fixture(scope="class")
    @classmethod
    def camera(cls):
        return tiny_camera(96, 72, fov_deg=60.0)

    @pytest.fixture(scope="class")
    @classmethod
    def database(cls, mock_renderer, camera) -> list[View]:
        views = []
        for i in range(GRID[0]):
            for j in range(GRID[1]):
                pose = nadir_pose(HEIGHT, x=i * SPACING, y=j * SPACING)
                views.append(View(f"db_{i}_{j}.png", camera, pose, image=_render(mock_renderer, camera, pose)))
        return views

    @pytest.fixture(scope="class")
    @classmethod
    def _built_once(cls) -> dict:
        """Holds the retriever that ``built`` built for this test class."""
        return {}

    @pytest.fixture
    def built(self, request, _built_once, database, mock_renderer, tmp_path_factory) -> Retriever:
        """A ``retriever`` built on the database, once per test class (a build takes seconds): the
        tests that take it only retrieve; the tests that build take ``retriever`` instead."""
        if "retriever" not in _built_once:
            retriever = request.getfixturevalue("retriever")
            retriever.build(database, scene=ground_grid_scene(size=8), renderer=mock_renderer,
                            cache_dir=tmp_path_factory.mktemp("retriever_cache"))
            _built_once["retriever"] = retriever
        return _built_once["retriever"]

    # ------------------------------------------------------------------ interface promises
    def test_is_a_retriever(self, retriever):
        assert isinstance(retriever, Retriever)

    def test_hits_are_well_formed(self, built, database, mock_renderer, camera):
        query = _render(mock_renderer, camera, nadir_pose(HEIGHT, x=0.4 * SPACING, y=0.3 * SPACING))
        hits = built.retrieve(query)
        assert isinstance(hits, list) and hits, "retrieve() must return a non-empty list of hits"
        database_ids = {id(v) for v in database}
        by_source: dict[str, list[RetrievalHit]] = {}
        for hit in hits:
            assert isinstance(hit, RetrievalHit)
            assert hit.source in ("real", "rendered")
            assert isinstance(hit.score, float) and math.isfinite(hit.score)
            if hit.source == "real":
                assert id(hit.view) in database_ids, "a real hit must be one of the database views"
            by_source.setdefault(hit.source, []).append(hit)
        assert "real" in by_source, "the real database views must be searched"
        for source, source_hits in by_source.items():
            assert [h.rank for h in source_hits] == list(range(len(source_hits))), f"{source} ranks must be 0, 1, ..."
            scores = [h.score for h in source_hits]
            assert scores == sorted(scores, reverse=True), f"{source} hits must be best first"
            assert len({id(h.view) for h in source_hits}) == len(source_hits), f"{source} hits repeat a view"
        assert len(by_source["real"]) <= len(database)

    def test_rendered_hits_have_pose_and_image(self, built, mock_renderer, camera):
        query = _render(mock_renderer, camera, nadir_pose(HEIGHT, x=0.5 * SPACING, y=0.5 * SPACING))
        for hit in built.retrieve(query):
            if hit.source != "rendered":
                continue
            pose = hit.view.cam_from_world
            assert pose is not None and tuple(pose.shape) == (4, 4) and bool(torch.isfinite(pose).all())
            assert torch.allclose(pose[:3, :3].double() @ pose[:3, :3].double().T, torch.eye(3, dtype=torch.float64), atol=1e-6)
            image = hit.view.load_image()
            assert tuple(image.shape) == (hit.view.camera.height, hit.view.camera.width, 3)
            assert image.dtype == torch.float32 and float(image.min()) >= 0.0 and float(image.max()) <= 1.0

    def test_query_is_not_modified(self, built, mock_renderer, camera):
        query = _render(mock_renderer, camera, nadir_pose(HEIGHT, x=3.0, y=2.0))
        before = query.clone()
        built.retrieve(query)
        assert torch.equal(query, before)

    def test_rebuild_is_allowed(self, retriever, database, mock_renderer, camera, tmp_path):
        query = _render(mock_renderer, camera, nadir_pose(HEIGHT, x=SPACING, y=SPACING))
        retriever.build(database, scene=ground_grid_scene(size=8), renderer=mock_renderer, cache_dir=tmp_path / "cache")
        first = [(h.view.name, h.source) for h in retriever.retrieve(query)]
        retriever.build(database, scene=ground_grid_scene(size=8), renderer=mock_renderer, cache_dir=tmp_path / "cache")
        assert [(h.view.name, h.source) for h in retriever.retrieve(query)] == first

    def test_lazily_loaded_database(self, retriever, database, mock_renderer, camera, tmp_path):
        lazy = [View(v.name, v.camera, v.cam_from_world, loader=(lambda image=v.image: image)) for v in database]
        retriever.build(lazy, scene=ground_grid_scene(size=8), renderer=mock_renderer, cache_dir=tmp_path / "lazy")
        hits = retriever.retrieve(database[4].image)
        assert any(h.source == "real" for h in hits)

    @pytest.mark.parametrize(
        "make_query",
        [
            pytest.param(lambda: torch.full((72, 96, 3), 0.5), id="constant"),
            pytest.param(lambda: torch.zeros(72, 96, 3), id="black"),
            pytest.param(lambda: torch.rand(7, 5, 3, generator=torch.Generator().manual_seed(0)), id="tiny"),
            pytest.param(lambda: torch.rand(40, 300, 3, generator=torch.Generator().manual_seed(1)), id="wide"),
        ],
    )
    def test_hard_queries_do_not_raise(self, built, make_query):
        hits = built.retrieve(make_query())
        assert all(math.isfinite(h.score) for h in hits)
        assert any(h.source == "real" for h in hits)

    # ------------------------------------------------------------------ accuracy
    def test_identical_query_retrieves_itself(self, built, database):
        if not self.checks_accuracy:
            pytest.skip("this retriever does not claim accuracy (checks_accuracy = False)")
        for view in (database[0], database[5], database[-1]):
            real = [h for h in built.retrieve(view.image) if h.source == "real"]
            assert real[0].view.name == view.name

    def test_nearby_query_retrieves_a_nearby_view(self, built, database, mock_renderer, camera):
        if not self.checks_accuracy:
            pytest.skip("this retriever does not claim accuracy (checks_accuracy = False)")
        target = database[4]
        center = camera_center(target.cam_from_world)
        query_pose = nadir_pose(HEIGHT, x=float(center[0]) + 0.2 * SPACING, y=float(center[1]) - 0.15 * SPACING)
        best = [h for h in built.retrieve(_render(mock_renderer, camera, query_pose)) if h.source == "real"][0]
        distance = float((camera_center(best.view.cam_from_world) - camera_center(query_pose)).norm())
        assert distance < SPACING, f"best real hit {best.view.name} is {distance:.1f} units from the query"
