"""Slicing: mesh repair and placement, layers, walls, beads."""
