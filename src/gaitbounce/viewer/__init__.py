"""viewer wing."""
