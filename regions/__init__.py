"""Region sets and engines (viable, controllable, strict and extended regions)."""
