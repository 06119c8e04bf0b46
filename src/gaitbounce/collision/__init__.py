"""collision wing."""
