"""The sharded Zarr v3 sample store: schema (``schema``), location (``location``), writer, reader, verify."""

import warnings as _warnings

# The completion markers (``shards/NNNNNN.json``) are plain objects next to the arrays; zarr warns about
# them when it lists the group. They are part of the format, so the warning is noise.
_warnings.filterwarnings("ignore", message="Object at shards is not recognized", category=UserWarning)


def remove_store(url: str) -> dict:
    """Delete the sample store at ``url`` and nothing else (see :func:`shared.store.safety.remove_store`)."""
    from shared.store.safety import remove_store as _remove

    return _remove(url)
