"""Simulated users of the 3D mouse: the human motor model (`agents.human.HumanUser`, the
default user of the studies and scripts), scripted reaches (`ScriptedUser`: sensor-paced,
for tracker studies), the paper's four-phase script, and learned users (stable-baselines3)."""

from agents.base import RandomUser, User
from agents.paper import PaperUser, paper_motion
from agents.scripted import ScriptedUser, ScriptedUserConfig

__all__ = ["PaperUser", "RandomUser", "ScriptedUser", "ScriptedUserConfig", "User", "paper_motion"]

# Learned users (agents.learned) load lazily: `import agents` does not pull in torch.
_LEARNED = ("LearnedUser", "LearnedUserConfig")
__all__ += list(_LEARNED)


def __getattr__(name: str):
    if name in _LEARNED:
        from agents import learned

        return getattr(learned, name)
    raise AttributeError(f"module 'agents' has no attribute {name!r}")
