"""Subcommands of the dem-drum CLI (one module each, see dem_drum.cli)."""
