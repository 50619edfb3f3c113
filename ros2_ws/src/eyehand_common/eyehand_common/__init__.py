"""Shared parts of the eyehand graph: the interface contract, node base, images, messages, bags and replay, I/O, seeds."""
