"""Simulated users of the 3D mouse: scripted reaches (minimum jerk, motor noise, corrective
submovements, clicks), the paper's four-phase script, and learned users (stable-baselines3)."""

from agents.base import User
from agents.paper import PaperUser, paper_motion
from agents.scripted import ScriptedUser, ScriptedUserConfig

__all__ = ["PaperUser", "ScriptedUser", "ScriptedUserConfig", "User", "paper_motion"]
