"""Wii Remote + Nunchuk input over hidapi, replay and simulated sources, recording, captures."""
