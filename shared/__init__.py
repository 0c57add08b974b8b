"""depthgrasp's pure domain library.

Geometry, objects, hands, grasp planning, rendering, sample selection, the
store schema and AVPP. This package never imports fastapi, celery, redis or
torch (``tests/unit/test_import_purity.py`` proves it).
"""

__version__ = "0.1.0"
