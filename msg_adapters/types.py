"""The ROS type name of a message object, as bags and MCAP schemas spell it."""


def type_name(msg) -> str:
    """``'sensor_msgs/msg/JointState'`` of a JointState (rosidl modules are
    ``<package>.msg._<snake_name>``)."""
    cls = type(msg)
    package = cls.__module__.split('.')[0]
    return f'{package}/msg/{cls.__name__}'
