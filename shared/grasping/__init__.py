"""Analytic grasp planning: hand closing, contacts, wrench-space quality, robustness, planners.

Submodules are imported on use (``shared.grasping.wrench``, ``.closing``, ``.contacts``,
``.evaluate``, ``.robustness``, ``.planners``, ``.cache``); this package imports nothing heavy.
"""
