"""Command-line tools around the vehicle (``python -m autopilot.tools.<name>``)."""
