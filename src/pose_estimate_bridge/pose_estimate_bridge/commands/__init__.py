"""Subcommands of ./grasp-eval owned by this package."""
