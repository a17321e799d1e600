"""Simulated users: scripted reaches, the paper's four-phase script, learned users
(stable-baselines3). Filled in by the users issue."""
