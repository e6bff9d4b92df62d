"""The in-process simulation: the flight loop on the emulator's simulation core, the scenario
files read for it, the FW suite and its sweeps."""
