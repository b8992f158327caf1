"""Evaluation: pose errors, recall tables, summaries, reports and plots of runs.

* :mod:`.records` -- read/write ``results.jsonl`` (atomic appends, truncated-line tolerant), ``load_run``.
* :mod:`.metrics` -- ``pose_errors``, ``recall`` and the counting rules (failed = miss).
* :mod:`.summary` -- ``summarize(records)``: what ``summary.json`` holds.
* :mod:`.tables`, :mod:`.report` -- markdown tables in the paper's layout, ``write_report``, ``make_split_image``.
* :mod:`.plots` -- PNG figures (matplotlib Agg).
* :mod:`.compare` -- several runs / a sweep folder: shard merge and labels by differing overrides.

Nothing is imported here so that ``import lsgsfw.eval.records`` stays light.
"""
