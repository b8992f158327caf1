"""The paper's split of a model's images into database and queries."""

from __future__ import annotations


def split_names(names: list[str], query_every: int = 3, query_offset: int = 0) -> tuple[list[str], list[str]]:
    """``(database, queries)``: names sorted, the ``i``-th with ``i % query_every == query_offset`` is a query.

    ``query_every=3, query_offset=0`` is the paper's split (every third image, starting with the
    first). ``query_every=0`` makes every image a database image (queries come from elsewhere).
    """
    if query_every < 0 or query_every == 1:
        raise ValueError(f"query_every must be 0 (no queries) or >= 2 (1 would leave no database), got {query_every}")
    if query_every and not 0 <= query_offset < query_every:
        raise ValueError(f"query_offset must be in [0, query_every={query_every}), got {query_offset}")
    ordered = sorted(names)
    if not query_every:
        return ordered, []
    queries = [name for i, name in enumerate(ordered) if i % query_every == query_offset]
    database = [name for i, name in enumerate(ordered) if i % query_every != query_offset]
    return database, queries


__all__ = ["split_names"]
