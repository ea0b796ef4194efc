"""The live application, everything with a wall clock: player, kiosk and its HTTP API, audio output, camera, editor."""
