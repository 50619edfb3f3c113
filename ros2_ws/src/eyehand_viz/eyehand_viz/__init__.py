"""eyehand_viz: the graph live (or a recorded bag) in Foxglove."""
