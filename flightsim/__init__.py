"""Flight dynamics and the rendered world: JSBSim multirotors, wind, scene and camera. No MAVLink here."""
