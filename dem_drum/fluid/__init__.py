"""Navier–Stokes for the water in the rotating tube (frame co-rotating with the tube)."""

from .solver import TubeFlow, auto_dt, stable_dt  # noqa: F401

__all__ = ["TubeFlow", "auto_dt", "stable_dt"]
