"""High-speed video: frame sources (readers) and orifice segmentation."""
