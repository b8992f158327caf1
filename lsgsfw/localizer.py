"""Localization of one query: the three phases of LSGS-Loc, reading top to bottom like the paper.

Phase 1 retrieves candidates, Phase 2 estimates the rotation relative to a render at each candidate,
anchors the search at the back-projected centre correspondence and searches the camera centre along
the viewing ray, Phase 3 refines the best searched pose photometrically.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import torch

from .geometry import pose_to_qvec_tvec
from .geometry.projection import backproject_pixel
from .interfaces import Refiner, RelPose, Renderer, Retriever, Searcher
from .reference_views import nearest_database_views
from .types import Camera, GaussianScene, RefineResult, RetrievalHit, SearchProblem, SearchResult, View
from .verification import pose_confidence


class StageError(RuntimeError):
    """A stage failed for one query; ``stage`` names it."""

    def __init__(self, stage: str, message: str) -> None:
        super().__init__(f"{stage}: {message}")
        self.stage = stage


@dataclass
class Stages:
    """The components of a run; later phases are ``None`` when they are not run."""

    renderer: Renderer
    retriever: Retriever
    relpose: RelPose | None = None
    searcher: Searcher | None = None
    refiner: Refiner | None = None


@dataclass
class QueryOutcome:
    """Per-phase poses (``[4, 4]`` cam_from_world) and what happened on the way."""

    poses: dict[int, torch.Tensor] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    diagnostics: dict[str, Any] = field(default_factory=dict)
    refine: RefineResult | None = None


@dataclass
class Localizer:
    """Runs the phases for one query image; settings from ``PipelineConfig``."""

    stages: Stages
    scene: GaussianScene
    phases: int = 3
    relpose_min_confidence: float = 0.2
    anchor_min_alpha: float = 0.5
    anchor_radius: int = 2
    min_confidence: float = 0.22  # below this the query is flagged as a (self-declared) failure
    accept_search_confidence: float = math.inf  # a search result this confident ends the candidate loop
    retry_search_with_photo: bool = False  # no result from the renders: search again with the database photos
    database: list[View] = field(default_factory=list)  # the real database views, for refine_photos
    refine_photos: int = 0  # database photos nearest to the Phase-2 pose handed to the refiner
    refine_check_chi2: float = math.inf  # the refined pose pulled back where the searcher's correspondences reject it
    refine_check_at: str = "refined"  # the pose whose render the query is matched with for that check (or "search")

    def localize(self, query: torch.Tensor, camera: Camera, outcome: QueryOutcome) -> QueryOutcome:
        """Fill ``outcome`` phase by phase (so that a failure keeps the earlier phases)."""
        started = time.perf_counter()
        hits = self._retrieve(query, outcome)
        if self.phases >= 2:
            search = self._search(query, camera, hits, outcome)
            outcome.poses[2] = search.cam_from_world.detach().double()
        if self.phases >= 3:
            outcome.refine = self._refine(query, camera, outcome.poses[2], outcome)
            outcome.poses[3] = outcome.refine.cam_from_world.detach().double()
            self._check_refined(query, camera, outcome)
        self._verify(query, camera, outcome)
        outcome.timings["total"] = time.perf_counter() - started
        return outcome

    def _check_refined(self, query: torch.Tensor, camera: Camera, outcome: QueryOutcome) -> None:
        """``refine_check_chi2``: where the searcher's correspondences (the query matched with the render
        at the refined pose, or at the Phase-2 pose: ``refine_check_at``) reject the refined pose (chi2
        above the threshold), it is pulled back towards their best pose just far enough
        (:mod:`lsgsfw.pose_check`). A check that cannot be made leaves the pose as refined."""
        if not math.isfinite(self.refine_check_chi2):
            return
        t0 = time.perf_counter()
        info: dict[str, Any] = {"threshold": self.refine_check_chi2, "at": self.refine_check_at}
        matched_at = outcome.poses[3] if self.refine_check_at == "refined" else outcome.poses[2]
        try:
            check = self.stages.searcher.pose_check(query, camera, matched_at, self.scene, self.stages.renderer)
        except Exception as error:  # noqa: BLE001 -- the refined pose stands; the reason is recorded
            check, info["error"] = None, f"{type(error).__name__}: {error}"
        if check is None:
            info.setdefault("skipped", "the searcher gave no correspondences to check against")
        else:
            pose, kept, chi2 = check.pull_back(outcome.poses[3], self.refine_check_chi2)
            info.update(chi2=chi2, kept=kept, correspondences=int(check.points_world.shape[0]))
            if kept < 1.0:  # the refiner's own pose, which the phases no longer hold
                qvec, tvec = pose_to_qvec_tvec(outcome.poses[3].double())
                info["refined"] = {"qvec": qvec, "tvec": tvec}
            outcome.poses[3] = pose.to(outcome.poses[3])
        outcome.diagnostics["refine_check"] = info
        outcome.timings["refine_check"] = time.perf_counter() - t0

    def _verify(self, query: torch.Tensor, camera: Camera, outcome: QueryOutcome) -> None:
        """Confidence of the final pose, and the flag of a query the pipeline believes failed."""
        t0 = time.perf_counter()
        final = outcome.poses[max(outcome.poses)]
        confidence = pose_confidence(query, camera, final, self.scene, self.stages.renderer)
        outcome.diagnostics["confidence"] = confidence
        outcome.diagnostics["believed_failed"] = confidence < self.min_confidence
        outcome.timings["verify"] = time.perf_counter() - t0

    # Phase 1 -------------------------------------------------------------------------------
    def _retrieve(self, query: torch.Tensor, outcome: QueryOutcome) -> list[RetrievalHit]:
        t0 = time.perf_counter()
        # the retriever describes the query where it described the database images (the CPU side;
        # its networks have their own device option); a no-op copy when the pipeline runs on the CPU
        hits = self.stages.retriever.retrieve(query.cpu())
        outcome.timings["retrieval"] = time.perf_counter() - t0
        if not hits:
            raise StageError("retrieval", "the retriever returned no candidates")
        best = max(hits, key=lambda hit: hit.score)
        outcome.poses[1] = best.view.cam_from_world.double()
        outcome.diagnostics["retrieval"] = [
            {"name": hit.view.name, "source": hit.source, "score": float(hit.score), "rank": hit.rank} for hit in hits
        ]
        return hits

    # Phase 2 -------------------------------------------------------------------------------
    def _search(self, query: torch.Tensor, camera: Camera, hits: list[RetrievalHit], outcome: QueryOutcome) -> SearchResult:
        """Relative pose for every candidate, then the photometric search, best loss wins.

        Candidates whose relative pose is trusted are searched first, and the fallback ones only
        when none of those gives a result: with the reference rotation kept at a wrong place, a
        close-up of a plain surface can reach a lower photometric loss than a correct but slightly
        misaligned view, so a fallback candidate must not outrank a trusted one (and need not be
        rendered Ns+1 times when it cannot win). A searcher that estimates the whole pose (PnP) skips
        RelPose; every candidate is then trusted, taken in retrieval order, and the first result whose
        ``diagnostics["confidence"]`` reaches ``accept_search_confidence`` ends the loop. When no
        candidate gives a result and ``retry_search_with_photo`` is set, a searcher that accepts a
        reference photo gets one more pass with the candidates' database photos.
        """
        assert self.stages.relpose is not None and self.stages.searcher is not None
        outcome.timings.setdefault("relpose", 0.0)
        outcome.timings.setdefault("search", 0.0)
        infos = [{"name": hit.view.name, "source": hit.source} for hit in hits]
        # A searcher that needs no relative pose gets its problems built one at a time, so that the
        # candidates after an accepted one are never rendered.
        lazy = not getattr(self.stages.searcher, "uses_relative_pose", True)
        problems = [None if lazy else self._search_problem(query, camera, hit, outcome, info) for hit, info in zip(hits, infos)]
        best: SearchResult | None = None
        accepted = False
        for trusted in (True, False):
            for index, (hit, info) in enumerate(zip(hits, infos)):
                if accepted:
                    info.setdefault("skipped", "an earlier candidate was accepted")
                    continue
                if lazy and "relpose_trusted" not in info:
                    problems[index] = self._search_problem(query, camera, hit, outcome, info)
                problem = problems[index]
                if problem is None or info["relpose_trusted"] != trusted:
                    continue
                result = self._search_candidate(problem, info, outcome)
                if result is None:
                    continue
                if best is None or result.loss < best.loss:
                    best = result
                # the searcher's own confidence (e.g. PnP inliers) may make the other candidates unnecessary
                if self._accepts(result):
                    info["accepted"] = accepted = True
                    best = result
            if best is not None:
                break
        if best is None and self.retry_search_with_photo and getattr(self.stages.searcher, "accepts_reference_photo", False) \
                and not getattr(self.stages.searcher, "uses_reference_photo", False):
            best = self._retry_with_photos(camera, hits, problems, infos, outcome)
        outcome.diagnostics["candidates"] = infos
        if best is None:
            retried = " (nor with their database photos)" if "search_retry" in outcome.diagnostics else ""
            raise StageError("search", f"no retrieval candidate gave a result{retried}: " + "; ".join(i.get("error", "") for i in infos))
        return best

    def _accepts(self, result: SearchResult) -> bool:
        """Is the searcher's own confidence (e.g. PnP inliers / 100) enough to end the candidate loop?"""
        return float(result.diagnostics.get("confidence", 0.0)) >= self.accept_search_confidence

    def _search_candidate(self, problem: SearchProblem, info: dict, outcome: QueryOutcome) -> SearchResult | None:
        """One candidate's search; a failure is written to ``info["error"]`` and gives None."""
        t0 = time.perf_counter()
        try:
            result = self.stages.searcher.search(problem, self.scene, self.stages.renderer)
            if not torch.isfinite(result.cam_from_world).all():
                raise StageError("search", "the searcher returned a non-finite pose")
        except (StageError, ValueError, RuntimeError) as error:  # one bad candidate does not sink the query
            info["error"] = f"{type(error).__name__}: {error}"
            return None
        finally:
            outcome.timings["search"] += time.perf_counter() - t0
        info["loss"] = float(result.loss)
        return result

    def _retry_with_photos(self, camera: Camera, hits: list[RetrievalHit], problems: list[SearchProblem | None], infos: list[dict],
                           outcome: QueryOutcome) -> SearchResult | None:
        """The candidates searched again, each with its database photo in place of the render for
        matching (``pipeline.retry_search_with_photo``); the lowest loss wins, a confident result
        ends the loop as in the first pass. Each candidate's outcome goes to ``info["photo_retry"]``."""
        best: SearchResult | None = None
        outcome.diagnostics["search_retry"] = "photo"
        for hit, problem, info in zip(hits, problems, infos):
            if problem is None:
                continue
            retry: dict[str, Any] = {}
            photo = self._reference_photo(hit, camera, retry, wanted=True)
            info["photo_retry"] = retry
            if photo is None:
                retry.setdefault("error", "no database photo (a rendered view, or other intrinsics)")
                continue
            result = self._search_candidate(replace(problem, ref_image=photo), retry, outcome)
            if result is None:
                continue
            if best is None or result.loss < best.loss:
                best = result
            if self._accepts(result):
                retry["accepted"] = True
                return result
        return best

    def _search_problem(self, query, camera, hit, outcome, info) -> SearchProblem | None:
        """Render at the candidate, estimate the relative pose and back-project the anchor."""
        ref_cam_from_world = hit.view.cam_from_world.double()
        t0 = time.perf_counter()
        with torch.no_grad():
            ref_render = self.stages.renderer.render(self.scene, camera, ref_cam_from_world.to(self.scene.dtype))
        R_ref = ref_cam_from_world[:3, :3]
        if not getattr(self.stages.searcher, "uses_relative_pose", True):
            # the searcher estimates the whole pose itself (e.g. PnP): every candidate competes
            estimate = None
            info["relpose_trusted"] = True
        else:
            estimate = self.stages.relpose.estimate(query, camera, ref_render.rgb.float().clamp(0, 1), camera)
            info["relpose_confidence"] = float(estimate.confidence)
            info["relpose_trusted"] = estimate.confidence >= self.relpose_min_confidence
        outcome.timings["relpose"] += time.perf_counter() - t0
        if estimate is None:
            query_rotation = R_ref
            query_pixel = ref_pixel = torch.tensor([camera.cx, camera.cy], dtype=torch.float64)
        elif info["relpose_trusted"]:
            query_rotation = estimate.query_from_ref[:3, :3].double() @ R_ref
            query_pixel, ref_pixel = estimate.query_pixel.double(), estimate.ref_pixel.double()
        else:  # not trusted: keep the reference rotation and anchor at the image centre
            info["relpose_fallback"] = estimate.diagnostics.get("reason", "low confidence")
            query_rotation = R_ref
            query_pixel = ref_pixel = torch.tensor([camera.cx, camera.cy], dtype=torch.float64)
        anchor = backproject_pixel(ref_pixel, ref_render.depth, ref_render.alpha, camera, ref_cam_from_world,
                                   radius=self.anchor_radius, min_alpha=self.anchor_min_alpha)
        if anchor is None:
            info["error"] = f"no rendered depth (alpha >= {self.anchor_min_alpha}) around the anchor pixel {ref_pixel.tolist()}"
            return None
        anchor_world, anchor_depth = anchor
        info["anchor_depth"] = anchor_depth
        return SearchProblem(
            query=query, camera=camera, query_rotation=query_rotation, query_pixel=query_pixel,
            anchor_world=anchor_world, anchor_depth=anchor_depth, ref_cam_from_world=ref_cam_from_world,
            ref_render=ref_render, ref_camera=camera, ref_image=self._reference_photo(hit, camera, info),
        )

    def _reference_photo(self, hit: RetrievalHit, camera: Camera, info: dict, wanted: bool = False) -> torch.Tensor | None:
        """The candidate's database photo ``[H, W, 3]`` for a searcher that asks for it (or when
        ``wanted``), when it was taken with the query's intrinsics (the render it pairs with uses
        those); None otherwise."""
        if not (wanted or getattr(self.stages.searcher, "uses_reference_photo", False)) or hit.source != "real":
            return None
        if (hit.view.camera.width, hit.view.camera.height) != (camera.width, camera.height) or not torch.allclose(
                hit.view.camera.K.double(), camera.K.double()):
            info["reference_photo"] = "other intrinsics than the query: the render is used"
            return None
        try:
            return hit.view.load_image()
        except (OSError, ValueError) as error:  # a missing database photo falls back to the render
            info["reference_photo"] = f"{type(error).__name__}: {error}"
            return None

    # Phase 3 -------------------------------------------------------------------------------
    def _reference_views(self, init_cam_from_world: torch.Tensor, device: torch.device, outcome: QueryOutcome) -> list[View]:
        """The ``refine_photos`` database views nearest to the Phase-2 pose, photos loaded on
        ``device``; one that cannot be read is left out and named in the diagnostics."""
        views = []
        for view in nearest_database_views(self.database, init_cam_from_world, self.refine_photos):
            try:
                views.append(replace(view, image=view.load_image().to(device), loader=None))
            except (OSError, ValueError) as error:
                outcome.diagnostics.setdefault("refine_photos_skipped", []).append(f"{view.name}: {type(error).__name__}: {error}")
        return views

    def _refine(self, query, camera, init_cam_from_world, outcome) -> RefineResult:
        assert self.stages.refiner is not None
        t0 = time.perf_counter()
        references = self._reference_views(init_cam_from_world, query.device, outcome)
        # only passed when there are some, so a refiner written before the argument existed still runs
        extra = {"references": references} if references else {}
        result = self.stages.refiner.refine(query, camera, init_cam_from_world, self.scene, self.stages.renderer, **extra)
        outcome.timings["refine"] = time.perf_counter() - t0
        outcome.diagnostics["refine"] = {"stop_reason": result.stop_reason, "iterations": int(result.pose_history.shape[0]),
                                         "best_loss": float(result.best_loss), **_serialisable_diagnostics(result.diagnostics)}
        if references:
            outcome.diagnostics["refine"]["references"] = [view.name for view in references]
        return result


def _serialisable_diagnostics(values: dict[str, Any]) -> dict[str, Any]:
    """The entries of a stage's diagnostics that a record can hold: tensors of up to 64 values as
    lists (larger ones as None), JSON types as they are; anything else is left out."""
    out = {}
    for key, value in values.items():
        if isinstance(value, torch.Tensor):
            value = value.tolist() if value.numel() <= 64 else None
        if value is None or isinstance(value, (bool, int, float, str, list, dict)):
            out[key] = value
    return out


__all__ = ["Localizer", "QueryOutcome", "StageError", "Stages"]
