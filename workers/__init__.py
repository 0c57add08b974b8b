"""Celery workers: thin tasks over ``shared`` and ``training``, named in ``shared.contract``."""
