"""evolution wing."""
