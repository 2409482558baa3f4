"""The invariant checker."""
