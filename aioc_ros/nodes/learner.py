"""The AIOC learner node: learns w online from the operator and steers the learner camera.

rclpy glue only; the mathematics is :mod:`aioc_ros.online` and the message conversions are
:mod:`msg_adapters`.

Topics (QoS chosen per topic; docs/learner-node.md has the table):

=============================== ================================ =====================================
subscribed                      type                             QoS
=============================== ================================ =====================================
/game/state                     std_msgs/Float64MultiArray       reliable, keep last 1000, volatile
/operator/joint_states          sensor_msgs/JointState           reliable, keep last 1000, volatile
/demonstration/marker           std_msgs/String                  reliable, keep last 100, volatile
/camera/joint_states (optional) sensor_msgs/JointState           best effort, keep last 5 (sensor)
=============================== ================================ =====================================

Demonstration inputs are reliable with deep queues so that a burst (a bag replayed at 1 kHz)
is buffered rather than dropped; the camera's own reading only matters when fresh.

=============================== ================================ =====================================
published                       type                             QoS
=============================== ================================ =====================================
/camera/pan_command             sensor_msgs/JointState           reliable, keep last 10, volatile
/camera/planned_trajectory      trajectory_msgs/JointTrajectory  reliable, keep last 10, volatile
/learner/policy                 std_msgs/Float64MultiArray       reliable, keep last 1, transient local
/learner/weights                std_msgs/Float64MultiArray       reliable, keep last 1, transient local
/diagnostics                    diagnostic_msgs/DiagnosticArray  reliable, keep last 10, volatile
=============================== ================================ =====================================

The command is a JointState (not a bare Float64) because it then carries the joint name, the
stamp of the input it answers, and a velocity set-point, and a controller or a recorder can
read it like any other joint state. Policy and weights are latched (transient local) so that
a late subscriber gets the current ones.

Threads: the executor (single-threaded: rclpy's multi-threaded one costs more per message than
the callbacks themselves) only runs light callbacks -- input conversion and validation, and a
control tick that hands the current time to the planning thread. Planning (a receding-horizon
solve) runs on its own thread and publishes from there; a tick that finds it still busy is
counted as an overrun and skipped, so input callbacks never wait for a solve. w updates run on
a third thread fed by a queue, so learning never blocks the executor or the control loop.
"""
from __future__ import annotations

import queue
import sys
import threading
import time
from dataclasses import asdict
from pathlib import Path
from typing import Optional

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory

import msg_adapters as ma
from aioc_ros.online import LearnerConfig, OnlineAIOC, UpdateAbandoned

PACKAGE = 'aioc_ros'
CONFIG_NAME = 'learner.yaml'

QOS_INPUT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
QOS_MARKER = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
QOS_OUTPUT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
QOS_LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

TYPE_NAMES = {JointState: 'sensor_msgs/msg/JointState',
              Float64MultiArray: 'std_msgs/msg/Float64MultiArray',
              String: 'std_msgs/msg/String',
              JointTrajectory: 'trajectory_msgs/msg/JointTrajectory',
              DiagnosticArray: 'diagnostic_msgs/msg/DiagnosticArray'}


def _float_range(lo: float, hi: float) -> list:
    return [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]


def _int_range(lo: int, hi: int) -> list:
    return [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]


# name: (description, range (lo, hi) or None or 'auto', read_only). Defaults come from
# LearnerConfig. 'auto': a number or the string 'auto' (dynamically typed, so that both
# `-p game_state_window:=60` and `-p game_state_window:=auto` work; validated by LearnerConfig).
PARAMETERS = {
    'control_rate': ('Hz of the control timer: commands and plans', (0.5, 60.0), False),
    'horizon': ('H, frames planned ahead by each receding-horizon solve', (2, 600), False),
    'frame_rate': ('Hz of the learner decision steps (the data frames)', (1.0, 1000.0), True),
    'plan_tol': ('relative certified gap of each plan', (1e-9, 1.0), False),
    'stale_s': ('no plan from a game state older than this (s)', (0.01, 60.0), False),
    'game_state_window': ("frames of the causal moving mean of X the features use (1 = X_t, "
                          "the paper), or 'auto': chosen among selection_windows by validation "
                          "on the demonstrations", 'auto', False),
    'game_forecast': ("X over the horizon: 'hold' (the latest X), 'ridge' (learned from the "
                      "demonstrations), or 'auto' (chosen by validation)", None, False),
    'start_at_operator': ('each sequence starts the camera at the operator pan (Adv_SL)', None, False),
    'max_speed': ('learner camera speed limit, deg per frame', (0, 2), False),
    'max_accel': ('learner camera acceleration limit, deg per frame^2 (0 = none)', (0, 4), False),
    'slip': ('probability the learner camera keeps its velocity instead of the command', (0.0, 0.95), False),
    'pan_min': ('learner camera lower pan limit (deg)', (-30, 29), False),
    'pan_max': ('learner camera upper pan limit (deg)', (-29, 30), False),
    'learner_model': ("'parameters', or 'observed' (slip estimated from /camera/joint_states)", None, False),
    'model_min_transitions': ('observed transitions before the slip estimate is used', (1, 1000000), False),
    'joint_name': ('joint of the pan axis in JointState messages', None, True),
    'gap_s': ('silence (s) that ends a demonstrated sequence', (0.02, 60.0), False),
    'marker_grace_s': ("frames still accepted after an 'end' marker (s)", (0.0, 10.0), False),
    'min_frames': ('shorter sequences are not used as demonstrations', (2, 100000), False),
    'max_demonstrations': ('the demonstration set keeps the newest this many', (1, 100000), False),
    'pan_tolerance_deg': ('pan beyond [-30, 30] deg by more than this is rejected', (0.0, 10.0), False),
    'min_stamp_interval': ('header stamps closer than this (s) are a burst and rejected', (0.0, 1.0), False),
    'learn': ('update w from new demonstrations', None, False),
    'steps_per_demonstration': ('Algorithm 2 steps after each new demonstration', (0, 100), False),
    'batch_size': ('demonstrations per step: the newest and a random sample of the rest', (1, 1000), False),
    'step_size': ('AdaGrad base step of the w updates', (1e-6, 100.0), False),
    'l2': ('L2 regularisation of w', (0.0, 1000.0), False),
    'solve_tol': ('relative certified gap of each equilibrium while learning', (1e-9, 1.0), False),
    'max_strategies': ('prune warm-start strategy sets beyond this size', (2, 10000), False),
    'update_method': ("'subgradient' (online Algorithm 2 steps) or 'lp' (w re-solved over the "
                      "set by the one-LP fit)", None, False),
    'lp_bound': ("box bound |w_k| <= C of the one-LP fit, or 'auto': chosen among "
                 "selection_bounds by validation", 'auto', False),
    'lp_max_iter': ('pricing rounds of the one-LP fit', (1, 10000), False),
    'selection_windows': ("candidates of game_state_window: 'auto' (frames)", None, False),
    'selection_bounds': ("candidates of lp_bound: 'auto'", None, False),
    'selection_from': ('first selection of the auto settings at this many demonstrations, '
                       'then at twice the count of the last', (2, 100000), False),
}
EXTRA_PARAMETERS = {
    # name: (default, description, range, read_only)
    'state_file': ('', "model file (.npz: w, accumulator, settings), saved after each update; "
                   "the demonstrations are journaled in <state_file minus .npz>.journal/ as "
                   "they close; both reloaded on start; '' = no persistence", None, True),
    'record': ('', "MCAP file recording what the node receives and publishes; '' = off", None, True),
    'policy_period': (1.0, 'seconds between /learner/policy messages (a policy is H*305*5 values)',
                      (0.0, 3600.0), False),
    'diagnostics_period': (1.0, 'seconds between /diagnostics messages', (0.05, 3600.0), False),
}


def find_config() -> Optional[str]:
    """config/learner.yaml: installed share (ament index) first, then the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory
        path = Path(get_package_share_directory(PACKAGE)) / 'config' / CONFIG_NAME
        if path.is_file():
            return str(path)
    except Exception:        # PackageNotFoundError, or no AMENT_PREFIX_PATH (ros-on-pip.md)
        pass
    path = Path(__file__).resolve().parents[2] / 'config' / CONFIG_NAME
    return str(path) if path.is_file() else None


class LearnerNode(Node):
    """Subscriptions, timers, publishers and parameters around :class:`OnlineAIOC`."""

    def __init__(self, **kwargs):
        super().__init__('learner', **kwargs)
        defaults = asdict(LearnerConfig())
        for name, (description, bounds, read_only) in PARAMETERS.items():
            self._declare(name, defaults[name], description, bounds, read_only)
        for name, (default, description, bounds, read_only) in EXTRA_PARAMETERS.items():
            self._declare(name, default, description, bounds, read_only)
        config = self._config()
        reason = config.validate()
        if reason:
            raise ValueError(f'learner parameters: {reason}')
        self.online = OnlineAIOC(config, state_file=self._param('state_file'))
        for level, message in self.online.load_messages:
            if level == 'info':
                self.get_logger().info(message)
            else:
                self.get_logger().error(message)
        if self.online.persistence['status'] != 'off':
            self.get_logger().info(f'state {self.online.persistence["status"]}: '
                                   f'{self.online.persistence["detail"]}')
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

        record = self._param('record')
        self.recorder = None
        if record:
            from aioc_ros.data.recording import McapRecorder
            self.recorder = McapRecorder(record)

        self._received = {'game_state': 0, 'operator': 0, 'marker': 0, 'camera': 0}
        self._last_input_wall: Optional[float] = None
        self._last_policy_time = -1e18
        self._counts_lock = threading.Lock()

        inputs = control = MutuallyExclusiveCallbackGroup()   # one executor thread anyway
        joint = config.joint_name
        self.create_subscription(Float64MultiArray, '/game/state', self._on_game_state,
                                 QOS_INPUT, callback_group=inputs)
        self.create_subscription(JointState, '/operator/joint_states', self._on_operator,
                                 QOS_INPUT, callback_group=inputs)
        self.create_subscription(String, '/demonstration/marker', self._on_marker, QOS_MARKER,
                                 callback_group=inputs)
        self.create_subscription(JointState, '/camera/joint_states', self._on_camera,
                                 qos_profile_sensor_data, callback_group=inputs)
        self._joint = joint
        self.command_pub = self.create_publisher(JointState, '/camera/pan_command', QOS_OUTPUT)
        self.plan_pub = self.create_publisher(JointTrajectory, '/camera/planned_trajectory',
                                              QOS_OUTPUT)
        self.policy_pub = self.create_publisher(Float64MultiArray, '/learner/policy', QOS_LATCHED)
        self.weights_pub = self.create_publisher(Float64MultiArray, '/learner/weights',
                                                 QOS_LATCHED)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', QOS_OUTPUT)
        self.control_timer = self.create_timer(1.0 / config.control_rate, self._on_control,
                                               callback_group=control)
        # Diagnostics on the steady clock: with use_sim_time and no /clock yet (before a bag
        # plays) the node clock stands still, and a silent node would look dead.
        self.diagnostics_timer = self.create_timer(self._param('diagnostics_period'),
                                                   self._on_diagnostics, callback_group=control,
                                                   clock=Clock(clock_type=ClockType.STEADY_TIME))

        self._tick_lock = threading.Lock()
        self._tick_event = threading.Event()
        self._tick: Optional[tuple] = None
        self._overruns = 0
        self._stop = threading.Event()
        self._planner_thread = threading.Thread(target=self._plan_loop, name='aioc-control',
                                                daemon=True)
        self._planner_thread.start()
        self._work: queue.Queue = queue.Queue()
        self._worker = threading.Thread(target=self._work_loop, name='aioc-learning', daemon=True)
        self._worker.start()
        self._publish_weights()
        self.get_logger().info(
            f'learner up: {config.control_rate:g} Hz control, H={config.horizon} frames, '
            f'{len(self.online.learner.sequences)} demonstrations, config {find_config()}')

    # -- parameters ------------------------------------------------------------------------

    def _declare(self, name, default, description, bounds, read_only) -> None:
        d = ParameterDescriptor(description=description, read_only=read_only)
        if isinstance(default, tuple):
            default = list(default)
        if bounds == 'auto':
            d.dynamic_typing = True
        elif bounds is not None:
            if isinstance(default, bool):
                pass
            elif isinstance(default, int):
                d.integer_range = _int_range(*bounds)
            elif isinstance(default, float):
                d.floating_point_range = _float_range(*bounds)
        self.declare_parameter(name, default, d)

    def _param(self, name: str):
        return self.get_parameter(name).value

    def _config(self, overrides: Optional[dict] = None) -> LearnerConfig:
        values = {name: self._param(name) for name in PARAMETERS}
        values.update(overrides or {})
        return LearnerConfig.from_dict(values)

    def _on_set_parameters(self, params) -> SetParametersResult:
        """Refuse a change that makes the configuration inconsistent (with the reason)."""
        changes = {p.name: p.value for p in params if p.name in PARAMETERS}
        try:
            candidate = self._config(changes)
        except (TypeError, ValueError) as e:
            return SetParametersResult(successful=False, reason=str(e))
        reason = candidate.validate()
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params) -> None:
        """Rebuild the learner model (dynamics, planner) from the accepted parameters."""
        names = {p.name for p in params}
        config = self._config()
        self.online.reconfigure(config)
        if 'control_rate' in names:
            self.control_timer.timer_period_ns = int(1e9 / config.control_rate)
        if 'diagnostics_period' in names:
            self.diagnostics_timer.timer_period_ns = int(1e9 * self._param('diagnostics_period'))
        self.get_logger().info(f'parameters changed: {sorted(names)}; learner model rebuilt')

    # -- inputs ----------------------------------------------------------------------------

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _record(self, topic: str, msg, stamp_s: Optional[float] = None) -> None:
        if self.recorder is not None:
            t = int((self._now() if stamp_s is None else stamp_s) * 1e9)
            self.recorder.write(topic, TYPE_NAMES[type(msg)], serialize_message(msg), t)

    def _count(self, topic: str) -> None:
        with self._counts_lock:
            self._received[topic] += 1

    def _received_as(self, key: str, topic: str, msg, convert):
        """Count and record ``msg``, then convert it; None (counted as rejected) when it does
        not convert."""
        self._count(key)
        self._record(topic, msg)
        try:
            return convert(msg)
        except ma.AdapterError as e:
            self.online.reject(key, e.reason)
            return None

    def _on_game_state(self, msg: Float64MultiArray) -> None:
        x = self._received_as('game_state', '/game/state', msg, ma.game_state_from_msg)
        if x is not None and self.online.on_game_state(x, time.monotonic(), self._now()):
            self._last_input_wall = time.perf_counter()

    def _on_operator(self, msg: JointState) -> None:
        r = self._received_as('operator', '/operator/joint_states', msg, self._pan_reading)
        if r is not None:
            self.online.on_operator(r.stamp, r.pan_deg, time.monotonic())

    def _on_marker(self, msg: String) -> None:
        self._count('marker')
        self._record('/demonstration/marker', msg)
        self.online.on_marker(msg.data, time.monotonic())

    def _on_camera(self, msg: JointState) -> None:
        r = self._received_as('camera', '/camera/joint_states', msg, self._pan_reading)
        if r is not None:
            self.online.on_camera(r.pan_deg, r.velocity_deg_s, self._now())

    def _pan_reading(self, msg: JointState):
        return ma.pan_from_joint_state(msg, self._joint)

    # -- control ---------------------------------------------------------------------------

    def _on_control(self) -> None:
        """Control tick (executor thread): hand the time to the planning thread."""
        now = time.monotonic()
        self._queue_finished(now)
        with self._tick_lock:
            if self._tick is not None:
                self._overruns += 1       # the previous plan is still being solved
            self._tick = (now, self._last_input_wall)
        self._tick_event.set()

    def _plan_loop(self) -> None:
        while not self._stop.is_set():
            if not self._tick_event.wait(0.2):
                continue
            with self._tick_lock:
                tick, self._tick = self._tick, None
                self._tick_event.clear()
            if tick is None:
                continue
            try:
                self._control(*tick)
            except Exception as e:            # never let the control loop die
                self._log('error', f'control tick failed: {e}')

    def _control(self, now: float, input_wall: Optional[float]) -> None:
        cmd = self.online.control(now)
        if cmd is None:
            return
        fr = self.online.config.frame_rate
        command = ma.joint_state_from_pan(cmd.pan_deg, cmd.velocity_deg_s, cmd.stamp, self._joint)
        plan = cmd.plan
        # Points from the next frame on: states[0] is where the camera is now.
        trajectory = ma.trajectory_from_plan(cmd.stamp, plan.pan_deg[1:],
                                             plan.velocity_deg_s[1:], 1.0 / fr, self._joint,
                                             first_offset=1.0 / fr)
        trajectory.header.stamp = ma.seconds_to_stamp(plan.stamp)
        if not (self._publish(self.command_pub, command)
                and self._publish(self.plan_pub, trajectory)):
            return
        if input_wall is not None:
            self.online.note_latency(time.perf_counter() - input_wall)
        self._record('/camera/pan_command', command)
        self._record('/camera/planned_trajectory', trajectory)
        period = self._param('policy_period')
        if cmd.fresh and period > 0 and now - self._last_policy_time >= period:
            self._last_policy_time = now
            policy = ma.policy_to_msg(plan.policy)
            if self._publish(self.policy_pub, policy):
                self._record('/learner/policy', policy)

    def _log(self, level: str, message: str) -> None:
        """Log from a worker thread, unless the context has ended (the log would go to /rosout
        through an invalid publisher: 'Failed to publish log message to rosout')."""
        if self.context.ok():
            getattr(self.get_logger(), level)(message)

    def _publish(self, publisher, msg) -> bool:
        """Publish unless the context has ended (shutdown may come at any moment on another
        thread: the signal handler ends the context before destroy_node stops the threads)."""
        if not self.context.ok():
            return False
        try:
            publisher.publish(msg)
        except Exception:
            if self.context.ok():
                raise
            return False       # the context ended between the check and the publish
        return True

    def _queue_finished(self, now: float) -> None:
        for seq in self.online.finished_sequences(now):   # journaled (durable) when learning
            entry = self.online.journal_sequence(seq) if self.online.config.learn else None
            if entry is not None:
                self._log('info', f'accepted {seq.name} ({len(seq)} frames): journal entry '
                                  f'{entry}')
            self._work.put(seq)

    def _on_diagnostics(self) -> None:
        # Also here (steady clock): after a bag ends, sim time stops and so does the control
        # timer, but the last sequence still has to be closed and learned.
        self._queue_finished(time.monotonic())
        status = self.online.status()
        with self._counts_lock:
            received = dict(self._received)
        level, message = 'ok', 'learning' if self.online.config.learn else 'learning paused'
        if self.online.persistence['status'] == 'corrupt':
            level, message = 'warn', 'state file was unreadable and moved aside'
        elif status['journal_set_aside']:
            level, message = 'warn', f'journal: {status["journal_set_aside"]} entries did not ' \
                                     f'load and were set aside'
        elif status['solver_failures']:
            level, message = 'warn', f'{status["solver_failures"]} solver failures (last good ' \
                                     f'policy kept)'
        values = {**{f'received/{k}': v for k, v in received.items()},
                  'pending_updates': self._work.unfinished_tasks, 'control_overruns': self._overruns,
                  **status}
        msg = ma.diagnostic_array(self._now(), [
            ma.diagnostic_status('learner: aioc', level, message, values, hardware_id='camera')])
        if self._publish(self.diagnostics_pub, msg):
            self._record('/diagnostics', msg)

    # -- learning --------------------------------------------------------------------------

    def _work_loop(self) -> None:
        # First what the saved model had not learned of the journal (a crash during an update).
        pending = self.online.relearn_pending
        if pending:
            self._update(self.online.relearn, f'{pending} journaled demonstrations to relearn')
        while True:
            batch = [self._work.get()]
            # Sequences that queued up during the last update are learned in one update.
            while True:
                try:
                    batch.append(self._work.get_nowait())
                except queue.Empty:
                    break
            stop_after = batch[-1] is None
            batch = [b for b in batch if b is not None]
            try:
                if batch and not self._stop.is_set():
                    self._update(lambda: self.online.learn(batch), batch[-1].name)
            finally:
                for _ in range(len(batch) + int(stop_after)):
                    self._work.task_done()
            if stop_after:
                return

    def _update(self, learn, what: str) -> None:
        """One w update (``learn()``), logged and published; a failure keeps the previous w."""
        try:
            report = learn()
        except UpdateAbandoned:           # shutdown during the update: nothing to report
            return
        except Exception as e:
            self.online.reject('demonstration', 'update_failed')
            self._log('error', f'w update failed ({what}): {e}')
            return
        if report is not None and report.selection is not None:
            v, sel = report.selection['validation'], report.selection
            self._log(
                'info', f'settings chosen on {v["n_validation"]} demonstrations ({v["n_folds"]} '
                f'folds) in {v["seconds"]:.0f} s: game_state_window '
                f'{sel["game_state_window"]}, lp_bound {sel["lp_bound"]:g}, forecast '
                f'{sel["forecast"]} (validation {v["loss"]:.2f} deg^2)')
        if report is not None and self._publish_weights():
            self._log(
                'info', f'{what}: {report.steps} steps over {report.demonstrations_used}/'
                f'{report.demonstrations_total} demonstrations in {report.seconds:.2f} s, '
                f'|g|={report.gradient_norm:.3g}')

    def _publish_weights(self) -> bool:
        msg = ma.weights_to_msg(self.online.learner.current_weights())
        if not self._publish(self.weights_pub, msg):
            return False
        self._record('/learner/weights', msg)
        return True

    def destroy_node(self) -> None:
        """Stop the threads (an update in progress is abandoned, a save finishes: it is
        atomic either way), then close the recording."""
        self._stop.set()
        self._planner_thread.join(timeout=5.0)
        self.online.close()
        self._work.put(None)
        self._worker.join(timeout=10.0)
        if self.recorder is not None:
            self.recorder.close()
        super().destroy_node()


def _argv_with_config(args: Optional[list]) -> list:
    """argv with config/learner.yaml loaded first, so command-line parameters override it."""
    argv = list(sys.argv if args is None else args)
    config = find_config()
    if config is None:
        return argv
    if not argv or argv[0].startswith('-'):      # a list of arguments without a program name
        argv = ['learner'] + argv
    head, tail = argv[:1], argv[1:]
    return head + ['--ros-args', '--params-file', config, '--'] + tail


def main(args=None) -> int:
    rclpy.init(args=_argv_with_config(args))
    node = None
    try:
        node = LearnerNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # A signal that ends the context while the executor takes a message makes rclpy 7.1
        # raise from take_message (RuntimeError 'Unable to convert call argument'): that is
        # the shutdown, not a fault. With the context still valid it is a fault.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
