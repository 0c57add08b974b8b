"""The sharded Zarr v3 sample store: schema (``schema``), location (``location``), writer, reader, verify."""

import warnings as _warnings

# The completion markers (``shards/NNNNNN.json``) are plain objects next to the arrays; zarr warns about
# them when it lists the group. They are part of the format, so the warning is noise.
_warnings.filterwarnings("ignore", message="Object at shards is not recognized", category=UserWarning)
