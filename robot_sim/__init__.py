"""Simulated NAO v5 and ASUS Xtion Pro in a World of Stairs (pybullet)."""
