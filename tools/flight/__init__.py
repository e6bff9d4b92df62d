"""The flight over UDP: the launcher's process wiring, the ground station, mission files and the
record rebuilt from a flight's logs."""
