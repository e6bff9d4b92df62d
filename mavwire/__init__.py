"""What the companion, the autopilot emulator and the tools share: the MAVLink wire.

The two programs import nothing of each other; this package holds the pieces both sides of a
MAVLink link need in the same form (the codec and its fast framing, the attitude quaternion, the
mission-item model, the mission transfer client, the exit-status table of the programs, the
reference airframe's numbers), so each is written once.
"""
