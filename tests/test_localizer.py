"""The three phases on the mock renderer's textured plane, with the real default plugins."""

from __future__ import annotations

import math

import pytest
import torch
from omegaconf import OmegaConf

from lsgsfw.geometry import center_error, look_at, pose_from_qvec_tvec, rotation_error_deg
from lsgsfw.localizer import Localizer, QueryOutcome, StageError, Stages
from lsgsfw.plugin import get_registry
from lsgsfw.testing import MockRenderer, ground_grid_scene, tiny_camera
from lsgsfw.types import View


def _pose(x: float, y: float, height: float = 4.0, yaw_deg: float = 0.0) -> torch.Tensor:
    yaw = math.radians(yaw_deg)
    up = torch.tensor([math.sin(yaw), math.cos(yaw), 0.0])
    return look_at(torch.tensor([x, y, height]), torch.tensor([x + 0.3, y + 0.2, 0.0]), up=up)


def _component(kind: str, name: str, **overrides):
    entry = get_registry().get(kind, name)
    cfg = OmegaConf.merge(OmegaConf.structured(entry.schema), overrides)
    return get_registry().create(kind, cfg)


@pytest.fixture(scope="module")
def setting():
    renderer = MockRenderer(detail=True)  # SIFT needs corners
    camera = tiny_camera(192, 144, fov_deg=70)
    database = []
    for index, (x, y) in enumerate([(i * 1.5, j * 1.5) for i in range(3) for j in range(3)]):
        pose = _pose(x, y)
        image = renderer.render(None, camera, pose).rgb.float()
        database.append(View(f"db_{index:02d}", camera, pose, image=image))
    retriever = _component("retriever", "anyloc", db_augmentation=False, num_clusters=8, image_size=0)
    retriever.build(database)
    return renderer, camera, database, retriever


def test_three_phases_improve_on_the_mock_plane(setting):
    renderer, camera, database, retriever = setting
    stages = Stages(
        renderer=renderer,
        retriever=retriever,
        relpose=_component("relpose", "opencv"),
        searcher=_component("searcher", "photometric"),
        refiner=_component("refiner", "laplacian", iterations=60),
    )
    scene = ground_grid_scene()  # ignored by the mock renderer; the localizer only passes it on
    localizer = Localizer(stages, scene)
    gt = _pose(1.9, 1.2, height=3.6, yaw_deg=8.0)
    query = renderer.render(None, camera, gt).rgb.float()
    outcome = localizer.localize(query, camera, QueryOutcome())
    errors = {phase: (float(rotation_error_deg(p, gt)), float(center_error(p, gt))) for phase, p in outcome.poses.items()}
    assert set(errors) == {1, 2, 3}
    assert errors[3][1] < errors[1][1] and errors[3][0] < errors[1][0]
    assert errors[3][1] < 0.1 and errors[3][0] < 0.5, errors
    assert {"retrieval", "relpose", "search", "refine", "total"} <= set(outcome.timings)


def test_a_failing_stage_keeps_the_earlier_phases(setting):
    renderer, camera, database, retriever = setting

    class BrokenSearcher(type(_component("searcher", "photometric"))):
        def search(self, problem, scene, renderer):
            raise StageError("search", "planted failure")

    searcher = BrokenSearcher(OmegaConf.structured(get_registry().get("searcher", "photometric").schema))
    stages = Stages(renderer, retriever, _component("relpose", "opencv"), searcher, None)
    outcome = QueryOutcome()
    with pytest.raises(StageError, match="planted failure"):
        Localizer(stages, ground_grid_scene()).localize(database[4].image, camera, outcome)
    assert 1 in outcome.poses and 2 not in outcome.poses
    assert all("planted failure" in c["error"] for c in outcome.diagnostics["candidates"])


def test_structure_based_search_skips_the_relative_pose_and_every_pose_gets_a_confidence(setting):
    renderer, camera, database, retriever = setting

    class CountingRelPose(type(_component("relpose", "opencv"))):
        calls = 0

        def estimate(self, *args, **kwargs):
            CountingRelPose.calls += 1
            return super().estimate(*args, **kwargs)

    relpose = CountingRelPose(OmegaConf.structured(get_registry().get("relpose", "opencv").schema))
    stages = Stages(renderer, retriever, relpose, _component("searcher", "pnp"), None)
    localizer = Localizer(stages, ground_grid_scene(), phases=2)
    gt = _pose(1.9, 1.2, height=3.6, yaw_deg=8.0)
    query = renderer.render(None, camera, gt).rgb.float()
    outcome = localizer.localize(query, camera, QueryOutcome())
    assert CountingRelPose.calls == 0
    assert float(center_error(outcome.poses[2], gt)) < 0.05 and float(rotation_error_deg(outcome.poses[2], gt)) < 0.5
    assert outcome.diagnostics["confidence"] > 0.8 and outcome.diagnostics["believed_failed"] is False
    assert all(c["relpose_trusted"] for c in outcome.diagnostics["candidates"])


def test_a_confident_search_result_ends_the_candidate_loop(setting):
    renderer, camera, database, retriever = setting
    stages = Stages(renderer, retriever, _component("relpose", "opencv"), _component("searcher", "pnp"), None)
    gt = _pose(1.9, 1.2, height=3.6, yaw_deg=8.0)
    query = renderer.render(None, camera, gt).rgb.float()
    eager = Localizer(stages, ground_grid_scene(), phases=2, accept_search_confidence=0.05).localize(query, camera, QueryOutcome())
    candidates = eager.diagnostics["candidates"]
    searched = [c for c in candidates if "loss" in c]
    assert len(searched) == 1 and searched[0]["accepted"]
    assert all(c.get("skipped") for c in candidates if c is not searched[0] and "error" not in c)
    thorough = Localizer(stages, ground_grid_scene(), phases=2).localize(query, camera, QueryOutcome())
    assert sum("loss" in c for c in thorough.diagnostics["candidates"]) > 1


def test_a_searcher_that_asks_for_the_database_photo_gets_it_and_no_other_does(setting):
    renderer, camera, database, retriever = setting
    seen = []

    class RecordingSearcher(type(_component("searcher", "pnp"))):
        def search(self, problem, scene, renderer):
            seen.append(problem.ref_image)
            return super().search(problem, scene, renderer)

    gt = _pose(1.9, 1.2, height=3.6, yaw_deg=8.0)
    query = renderer.render(None, camera, gt).rgb.float()
    photos = {view.name: view.image for view in database}
    for reference, expect_photo in (("photo", True), ("render", False)):
        seen.clear()
        searcher = RecordingSearcher(OmegaConf.merge(OmegaConf.structured(get_registry().get("searcher", "pnp").schema), {"reference": reference}))
        stages = Stages(renderer, retriever, _component("relpose", "opencv"), searcher, None)
        outcome = Localizer(stages, ground_grid_scene(), phases=2).localize(query, camera, QueryOutcome())
        searched = [c["name"] for c in outcome.diagnostics["candidates"] if "loss" in c or "error" in c]
        assert len(seen) == len(searched) > 0
        if expect_photo:
            assert all(torch.equal(image, photos[name]) for image, name in zip(seen, searched))
        else:
            assert all(image is None for image in seen)


def test_no_result_from_the_renders_retries_with_the_database_photos(setting):
    """pipeline.retry_search_with_photo: a searcher that finds nothing in any render (here a test
    double that refuses a problem without a photo) gets a second pass with the candidates' photos;
    without the option the query fails, and a query that succeeds from the renders sees no photo."""
    renderer, camera, database, retriever = setting
    pnp = type(_component("searcher", "pnp"))

    class NeedsPhoto(pnp):
        def search(self, problem, scene, renderer):
            if problem.ref_image is None:
                raise ValueError("PnP: too few correspondences in the render (test double)")
            return super().search(problem, scene, renderer)

    gt = _pose(1.9, 1.2, height=3.6, yaw_deg=8.0)
    query = renderer.render(None, camera, gt).rgb.float()
    searcher = NeedsPhoto(OmegaConf.structured(get_registry().get("searcher", "pnp").schema))
    stages = Stages(renderer, retriever, _component("relpose", "opencv"), searcher, None)
    outcome = Localizer(stages, ground_grid_scene(), phases=2, retry_search_with_photo=True).localize(query, camera, QueryOutcome())
    assert outcome.diagnostics["search_retry"] == "photo"
    retried = [c["photo_retry"] for c in outcome.diagnostics["candidates"] if "photo_retry" in c]
    assert retried and any("loss" in r for r in retried)
    assert all("too few correspondences in the render" in c["error"] for c in outcome.diagnostics["candidates"] if "photo_retry" in c)
    assert float(rotation_error_deg(outcome.poses[2], gt)) < 1.0
    with pytest.raises(StageError, match="no retrieval candidate gave a result: "):
        Localizer(stages, ground_grid_scene(), phases=2).localize(query, camera, QueryOutcome())

    class NeverFinds(pnp):
        def search(self, problem, scene, renderer):
            raise ValueError("PnP: too few correspondences (test double)")

    hopeless = Stages(renderer, retriever, _component("relpose", "opencv"), NeverFinds(OmegaConf.structured(get_registry().get("searcher", "pnp").schema)), None)
    with pytest.raises(StageError, match=r"gave a result \(nor with their database photos\)"):
        Localizer(hopeless, ground_grid_scene(), phases=2, retry_search_with_photo=True).localize(query, camera, QueryOutcome())

    seen = []

    class Recording(pnp):
        def search(self, problem, scene, renderer):
            seen.append(problem.ref_image)
            return super().search(problem, scene, renderer)

    plain = Stages(renderer, retriever, _component("relpose", "opencv"), Recording(OmegaConf.structured(get_registry().get("searcher", "pnp").schema)), None)
    succeeded = Localizer(stages=plain, scene=ground_grid_scene(), phases=2, retry_search_with_photo=True).localize(query, camera, QueryOutcome())
    assert seen and all(image is None for image in seen) and "search_retry" not in succeeded.diagnostics


class RecordingRefiner:
    """A test double for the Refiner: returns the initial pose and records the photos it was handed."""

    def __init__(self) -> None:
        self.references = None

    def refine(self, query, camera, init_cam_from_world, scene, renderer, references=()):
        from lsgsfw.types import RefineResult

        self.references = list(references)
        return RefineResult(init_cam_from_world, 0.0, init_cam_from_world[None], torch.zeros(1, dtype=torch.float64), "max_iterations")


def test_refine_photos_hands_the_nearest_database_photos_to_the_refiner(setting):
    renderer, camera, database, retriever = setting
    refiner = RecordingRefiner()
    stages = Stages(renderer=renderer, retriever=retriever, relpose=_component("relpose", "opencv"),
                    searcher=_component("searcher", "photometric"), refiner=refiner)
    broken = View("db_unreadable", camera, _pose(1.5, 1.5, height=4.1), loader=lambda: (_ for _ in ()).throw(OSError("no such file")))
    localizer = Localizer(stages, ground_grid_scene(), database=[broken, *database], refine_photos=3)
    gt = _pose(1.6, 1.4, height=3.8)
    outcome = localizer.localize(renderer.render(None, camera, gt).rgb.float(), camera, QueryOutcome())
    names = [view.name for view in refiner.references]
    start_center = -outcome.poses[2][:3, :3].T @ outcome.poses[2][:3, 3]
    distances = sorted((float((-v.cam_from_world[:3, :3].T @ v.cam_from_world[:3, 3] - start_center).norm()), v.name) for v in [broken, *database])
    nearest = [name for _, name in distances[:3]]
    assert "db_unreadable" in nearest  # the case meant: an unreadable photo among the nearest
    # the three nearest to the Phase-2 pose, the unreadable one left out and named
    assert names == [name for name in nearest if name != "db_unreadable"] and len(names) == 2
    assert all(view.image is not None for view in refiner.references)
    assert outcome.diagnostics["refine"]["references"] == names
    assert any("db_unreadable" in line and "no such file" in line for line in outcome.diagnostics["refine_photos_skipped"])


def test_nearest_database_views_skip_views_that_look_elsewhere():
    from lsgsfw.reference_views import nearest_database_views

    camera = tiny_camera(32, 24)
    query = _pose(0.0, 0.0)
    near_but_sideways = View("sideways", camera, look_at(torch.tensor([0.1, 0.0, 4.0]), torch.tensor([10.0, 0.0, 3.0])))
    farther = View("farther", camera, _pose(1.0, 0.0))
    rendered = View("rendered", camera, _pose(0.05, 0.0), source="rendered")
    assert [v.name for v in nearest_database_views([near_but_sideways, farther, rendered], query, 2)] == ["farther"]
    assert nearest_database_views([farther], query, 0) == []


class _SkewedRefiner:
    """A test double of the Refiner: returns the start turned by 1 deg (a refinement gone astray)."""

    def refine(self, query, camera, init_cam_from_world, scene, renderer, **extra):
        from lsgsfw.geometry import se3_exp
        from lsgsfw.types import RefineResult

        turned = se3_exp(torch.tensor([0.0, 0.0, 0.0, math.radians(1.0), 0.0, 0.0], dtype=torch.float64)) @ init_cam_from_world.double()
        return RefineResult(cam_from_world=turned, best_loss=0.0, pose_history=turned[None], loss_history=torch.zeros(1))


def test_a_refined_pose_the_pnp_matches_reject_is_pulled_back_and_the_check_recorded(setting):
    renderer, camera, database, retriever = setting
    stages = Stages(renderer, retriever, _component("relpose", "opencv"), _component("searcher", "pnp"), _SkewedRefiner())
    gt = _pose(1.9, 1.2, height=3.6, yaw_deg=8.0)
    query = renderer.render(None, camera, gt).rgb.float()
    unchecked = Localizer(stages, ground_grid_scene()).localize(query, camera, QueryOutcome())
    assert "refine_check" not in unchecked.diagnostics  # the Localizer's own default: no check
    assert float(rotation_error_deg(unchecked.poses[3], gt)) > 0.9
    checked = Localizer(stages, ground_grid_scene(), refine_check_chi2=16.8).localize(query, camera, QueryOutcome())
    info = checked.diagnostics["refine_check"]
    assert info["chi2"] > 16.8 and 0.0 <= info["kept"] < 0.5 and info["correspondences"] >= 12
    assert float(rotation_error_deg(checked.poses[3], gt)) < 0.5
    assert "refine_check" in checked.timings


class _TruthRefiner:
    """A test double of the Refiner: returns the true pose it was built with, whatever the start."""

    def __init__(self, truth):
        self.truth = truth

    def refine(self, query, camera, init_cam_from_world, scene, renderer, **extra):
        from lsgsfw.types import RefineResult

        return RefineResult(cam_from_world=self.truth.clone(), best_loss=0.0, pose_history=self.truth[None], loss_history=torch.zeros(1))


def test_the_check_is_matched_at_the_refined_pose_so_a_wrong_phase_2_does_not_pull_a_right_refinement_back(setting):
    """A test double of the searcher whose correspondences are those of the render it is matched with
    (its best pose is the pose it is matched at): a Phase-2 pose 1 deg off rejects the true pose,
    the refined pose itself accepts it."""
    from lsgsfw.geometry.projection import project_to_pixels
    from lsgsfw.geometry import se3_exp
    from lsgsfw.pose_check import PoseCheck

    renderer, camera, database, retriever = setting
    gt = _pose(1.9, 1.2, height=3.6, yaw_deg=8.0)
    skewed = se3_exp(torch.tensor([0.0, 0.0, 0.0, math.radians(1.0), 0.0, 0.0], dtype=torch.float64)) @ gt.double()

    class RenderMatchedSearcher(type(_component("searcher", "pnp"))):
        def search(self, problem, scene, renderer):
            from lsgsfw.types import SearchResult

            return SearchResult(cam_from_world=skewed.clone(), loss=0.0, candidate_centers=torch.zeros(1, 3),
                                candidate_losses=torch.zeros(1))

        def pose_check(self, query, camera, cam_from_world, scene, renderer):
            grid = torch.stack(torch.meshgrid(torch.linspace(0.0, 4.0, 6), torch.linspace(0.0, 4.0, 6), indexing="ij"), -1).reshape(-1, 2)
            points = torch.cat([grid, torch.zeros(grid.shape[0], 1)], 1).double()
            pose = cam_from_world.double()
            u, v, _ = project_to_pixels(points @ pose[:3, :3].T + pose[:3, 3], camera)
            noise = 0.3 * torch.sin(torch.arange(2 * points.shape[0], dtype=torch.float64)).reshape(-1, 2)  # fixed, not random
            return PoseCheck(points, torch.stack([u, v], -1) + noise, camera, pose)

    searcher = RenderMatchedSearcher(OmegaConf.structured(get_registry().get("searcher", "pnp").schema))
    stages = Stages(renderer, retriever, _component("relpose", "opencv"), searcher, _TruthRefiner(gt.double()))
    query = renderer.render(None, camera, gt).rgb.float()
    at_refined = Localizer(stages, ground_grid_scene(), refine_check_chi2=16.8).localize(query, camera, QueryOutcome())
    assert at_refined.diagnostics["refine_check"]["at"] == "refined"
    assert at_refined.diagnostics["refine_check"]["kept"] == 1.0
    assert float(rotation_error_deg(at_refined.poses[3], gt)) < 1e-6
    at_search = Localizer(stages, ground_grid_scene(), refine_check_chi2=16.8, refine_check_at="search").localize(query, camera, QueryOutcome())
    assert at_search.diagnostics["refine_check"]["at"] == "search"
    assert at_search.diagnostics["refine_check"]["kept"] < 0.5
    assert float(rotation_error_deg(at_search.poses[3], gt)) > 0.5
    refined = at_search.diagnostics["refine_check"]["refined"]  # the refiner's own pose, kept for the record
    assert torch.allclose(pose_from_qvec_tvec(refined["qvec"], refined["tvec"]), gt.double(), atol=1e-9)
    assert "refined" not in at_refined.diagnostics["refine_check"]  # nothing pulled back, nothing to keep


def test_a_check_that_cannot_be_made_leaves_the_refined_pose(setting):
    renderer, camera, database, retriever = setting

    class BrokenCheck(type(_component("searcher", "pnp"))):
        def pose_check(self, *args, **kwargs):
            raise RuntimeError("planted failure")

    searcher = BrokenCheck(OmegaConf.structured(get_registry().get("searcher", "pnp").schema))
    stages = Stages(renderer, retriever, _component("relpose", "opencv"), searcher, _SkewedRefiner())
    query = renderer.render(None, camera, _pose(1.9, 1.2, height=3.6, yaw_deg=8.0)).rgb.float()
    outcome = Localizer(stages, ground_grid_scene(), refine_check_chi2=16.8).localize(query, camera, QueryOutcome())
    assert outcome.diagnostics["refine_check"]["error"] == "RuntimeError: planted failure"
    assert float(rotation_error_deg(outcome.poses[3], outcome.poses[2])) == pytest.approx(1.0, abs=1e-6)
