"""The ArduCopter-like flight controller and its MAVLink face (SITL endpoint, camera component)."""
