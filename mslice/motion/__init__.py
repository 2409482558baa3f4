"""One robot's motion: primitives, loops, corners, travel, edge passes, timing."""
