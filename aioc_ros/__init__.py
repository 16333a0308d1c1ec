"""aioc_ros: adversarial inverse optimal control for imitation across embodiments (ROS 2)."""
__version__ = '0.1.0'
