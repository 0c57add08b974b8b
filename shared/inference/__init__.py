"""Pre- and post-processing around the network: depth decoding, segmentation, Z-Compensation, resampling."""
