"""Several robots: partition of the walls, blocks of moves, the schedule."""
