"""The dataset kind: what a dataset plugin's factory returns.

A dataset plugin registers ``registry.add("dataset", name, factory, schema)``; ``factory(cfg)``
reads (or generates) the data and returns a :class:`~lsgsfw.data.dataset.Dataset`: database views
with ``cam_from_world`` (``[4, 4]``, OpenCV axes), query views (ground-truth pose or None), pinhole
cameras whose size is the size of the loaded images, and the 3DGS map in the same world frame.
Unlike the stages, a dataset is data, not an algorithm, so its "interface" is that container;
:mod:`lsgsfw.testing.contracts.dataset` checks the promises.
"""

from __future__ import annotations

from ..data.dataset import Dataset

__all__ = ["Dataset"]
