"""Readers and writers: the only layer that touches the file system."""
