"""The experiments a lab runs the rig for: demo, sweep, step, analyze."""
