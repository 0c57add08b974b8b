"""The ``depthgrasp`` command line."""
