"""The QoS profiles of the learner node's topics, in one place for the node and its ports.

Demonstration inputs are reliable with deep queues, so that a burst (a bag replayed at 1 kHz) is
buffered rather than dropped. Outputs keep the last 10. What a late subscriber must still get
(policy, weights, a map, a terrain, the expected occupancy) is latched: transient local, keep
last 1, as nav2's map_server latches /map.
"""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def _reliable(depth: int, durability: DurabilityPolicy = DurabilityPolicy.VOLATILE) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


# Demonstrator frames and game states: a reliable reader that falls behind loses the oldest
# samples its history holds, and one lost frame changes w. 10000 holds 40 s of a 60 Hz topic
# played at 4x (1000 held 4 s, and a loaded node lost 11 frames of a bag that way).
QOS_INPUT = _reliable(10000)
QOS_MARKER = _reliable(100)          # begin/end markers
QOS_SETTING = _reliable(10)          # a setting input that is not latched (a goal)
QOS_OUTPUT = _reliable(10)           # commands, plans, diagnostics
QOS_LATCHED = _reliable(1, DurabilityPolicy.TRANSIENT_LOCAL)
