"""Subcommands of the mjnav CLI, one module each."""
