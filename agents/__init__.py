"""Learned gain-scheduling agents (stable-baselines3) on the softcontact environments."""
