"""Pure functions between ROS 2 messages and numpy arrays (no spinning, no maths)."""
