"""report.md of one run: table contents, plots, split images; make_split_image geometry."""

import numpy as np
import pytest
import torch

from lsgsfw.eval.records import make_record
from lsgsfw.eval.report import make_split_image, write_report
from lsgsfw.eval.summary import summarize
from lsgsfw.geometry import look_at


def nadir(x, y, z=50.0):
    return look_at(torch.tensor([x, y, z]), torch.tensor([x, y, 0.0]), up=torch.tensor([0.0, 1.0, 0.0]))


def shifted(x, y, dx):
    return nadir(x + dx, y)


@pytest.fixture
def run(tmp_path):
    records = []
    for i in range(4):
        gt = nadir(10.0 * i, 0.0)
        history = {"rotation_error_deg": [0.5, 0.05], "center_error": [3.0, 0.1 if i < 2 else 1.0]}
        records.append(
            make_record(f"img_{i:03d}.png", {1: shifted(10.0 * i, 0.0, 15.0), 2: shifted(10.0 * i, 0.0, 5.0), 3: shifted(10.0 * i, 0.0, 0.1 if i < 2 else 1.0)},
                        gt, timings={"retrieval": 0.5, "search": 1.0, "refine": 2.0, "total": 3.5},
                        refine_history=history, metadata={"challenging": i == 3})
        )
    records.append(make_record("img_004.png", {}, nadir(40.0, 0.0), status="failed", failed_stage="search",
                               error="ValueError: anchor | depth\nis empty"))
    return tmp_path, records


def test_report_tables_and_plots(run):
    run_dir, records = run
    summary = summarize(records)
    query = np.zeros((24, 32, 3), np.float32)
    render = np.ones((24, 32, 3), np.float32)
    path = write_report(run_dir, records, summary, database_centers=np.random.default_rng(0).normal(size=(10, 3)),
                        split_images=[("seq/img_000.png", query, render)])
    text = path.read_text()
    assert path == run_dir / "report.md"
    # phase ablation table in the paper's layout: thresholds as columns, recall in percent
    assert "| Method | 2°/20m | 1°/10m | 0.1°/0.2m |" in text
    # phase 1: centre 15 m off -> 4/5 at (2, 20), 0 at (1, 10)
    assert "| Phase 1 | 80.00 | 0.00 | 0.00 |" in text
    assert "| Phase 1+2 | 80.00 | 80.00 | 0.00 |" in text
    assert "| Phase 1+2+3 | 80.00 | 80.00 | 40.00 |" in text  # 0.1 m off for two queries, 1 m for two
    # median table
    assert "| Method | Rot. (°) ↓ | Trans. (m) ↓ | N |" in text
    assert "| Phase 1+2 | 0.0000 | 5.0000 | 4 |" in text
    # challenging subset, failed queries, counting rule, timings
    assert "## Challenging subset (N = 1, 0 failed)" in text
    assert "failed query counts as a miss" in text
    assert "| img_004.png | search | ValueError: anchor \\| depth is empty |" in text
    assert "| refine | 2.000 | 2.000 | 8.00 | 4 |" in text
    # plots and split images exist and are linked
    for png in ("plots/pass_rate.png", "plots/top_view.png", "split/seq_img_000.png"):
        assert (run_dir / png).is_file() and f"({png})" in text
    assert "| Pass rate (%) | 0.00 | 40.00 |" in text


def test_report_without_poses_or_gt(tmp_path):
    records = [make_record("a", {1: nadir(0.0, 0.0)})]
    path = write_report(tmp_path, records, summarize(records))
    text = path.read_text()
    assert "| Phase 1 | – | – | – |" in text
    assert "No query is flagged `challenging`" in text


def test_split_image_triangles_and_line():
    h, w = 30, 40
    query = np.zeros((h, w, 3), np.float32)
    query[..., 0] = 1.0  # red
    render = np.zeros((h, w, 3), np.float32)
    render[..., 2] = 1.0  # blue
    split = make_split_image(query, render)
    assert split.shape == (h, w, 3) and split.dtype == np.float32
    assert np.array_equal(split[h - 1, 0], [1, 0, 0])  # lower-left: query
    assert np.array_equal(split[0, w - 1], [0, 0, 1])  # upper-right: render
    assert np.array_equal(split[0, 0], [1, 1, 1]) and np.array_equal(split[h - 1, w - 1], [1, 1, 1])  # the line
    line = np.all(split == 1.0, axis=-1)
    assert line.sum() <= 2 * max(h, w)  # thin
    # every row has query pixels left of render pixels
    ys, xs = np.nonzero(split[..., 0] == 1.0)
    assert all(x <= (y + 1) * w / h for y, x in zip(ys, xs) if not line[y, x])


def test_split_image_accepts_uint8_and_torch_and_checks_shapes():
    query = (np.ones((8, 8, 3)) * 255).astype(np.uint8)
    render = torch.zeros(8, 8, 3)
    split = make_split_image(query, render, line_width=0)
    assert split[7, 0].tolist() == [1, 1, 1] and split[0, 7].tolist() == [0, 0, 0]
    with pytest.raises(ValueError, match="same shape"):
        make_split_image(np.zeros((8, 8, 3)), np.zeros((8, 9, 3)))
    with pytest.raises(ValueError, match=r"\[H, W, 3\]"):
        make_split_image(np.zeros((8, 8)), np.zeros((8, 8)))
