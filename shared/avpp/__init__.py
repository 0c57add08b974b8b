"""Approach Vector Post-Processing: move the open hand back along -Z_gcp until free of the depth points."""

from shared.avpp.core import AvppConfig, AvppResult, avpp, depth_primitives, placed_hulls, shifted_pose
from shared.avpp.table import avpp_on_table

__all__ = ["AvppConfig", "AvppResult", "avpp", "avpp_on_table", "depth_primitives", "placed_hulls",
           "shifted_pose"]
