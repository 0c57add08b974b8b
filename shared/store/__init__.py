"""The sharded Zarr v3 sample store: schema (``schema``), location (``location``), writer, reader, verify."""
