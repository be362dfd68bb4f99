"""Scripted intruder missions: the format, the shipped library and the player."""
