"""Compile: walls to a checked plan."""
