"""Scripted intruder missions: the format, the shipped library and the player.

- ``missions.loader.load_mission(path)`` -> ``missions.schema.Mission`` (errors: ``missions.errors.MissionError``)
- ``missions.waypoints.load_waypoints(path)``: QGC WPL 110 routes
- ``missions.library``: ``list_missions()``, ``resolve(name_or_path)``, ``load(name_or_path)``
- ``missions.player.MissionPlayer(mission, seed, home)``: start poses, per-step setpoints, reference path

Format reference: docs/missions.md.
"""
