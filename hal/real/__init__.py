"""Backends for the real cell's devices (see each module for what is and is not verified on hardware)."""
