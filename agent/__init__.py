"""The companion-computer side: talks to the vehicle only through MAVLink."""
