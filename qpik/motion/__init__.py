"""Online motion: time laws and controllers that run inside the user's own control loop."""
