"""The Table I harness (the paper's section IV): paired views, several methods, tables and a report.

* :mod:`training.evaluate.core`: one view / one object / one method (``evaluate_sample``,
  ``evaluate_object``, ``evaluate_objects``, ``summarize``, ``format_table``);
* :mod:`training.evaluate.run`: several methods on the same views, a process pool over objects;
* :mod:`training.evaluate.outputs`: ``table.csv``/``table.md`` per method, ``comparison.md``, the grasps file;
* :mod:`training.report`: the self-contained ``report.html``.
"""

from training.evaluate.core import (
    FAILURES,
    HarnessConfig,
    ObjectResult,
    ObjectRow,
    SampleOutcome,
    copy_rng,
    evaluate_object,
    evaluate_objects,
    evaluate_sample,
    format_table,
    mean_row,
    stable_hash,
    summarize,
    view_rng,
)

__all__ = [
    "FAILURES",
    "HarnessConfig",
    "ObjectResult",
    "ObjectRow",
    "SampleOutcome",
    "copy_rng",
    "evaluate_object",
    "evaluate_objects",
    "evaluate_sample",
    "format_table",
    "mean_row",
    "stable_hash",
    "summarize",
    "view_rng",
]
