"""The DigitEyes testbed's simulation side: MJCF hands and scenes, the headless camera
renderer and the camera rigs (later: interface mappings, the 3D-mouse display, the envs)."""

from digiteyes_env.rigs import RIG_NAMES, Rig, rig

__all__ = ["RIG_NAMES", "Rig", "rig"]
