"""sensing wing."""
