"""The AIOC learner node: learns w online from a demonstrator and drives the learner's body.

One managed (lifecycle) node for every task; rclpy glue only. The mathematics is
:mod:`aioc_ros.online`, the message conversions are :mod:`msg_adapters`, and what differs
between tasks -- their parameters, topics and messages -- is a small *port* per task in
:mod:`aioc_ros.nodes.ports` (``camera``: :mod:`.ports.camera`, ``navigation``:
:mod:`.ports.navigation`, where the topic tables are). The read-only parameter ``task`` picks it.

Common to every task:

=============================== ================================ =====================================
published                       type                             QoS
=============================== ================================ =====================================
/learner/policy                 std_msgs/Float64MultiArray       reliable, keep last 1, transient local
/learner/weights                std_msgs/Float64MultiArray       reliable, keep last 1, transient local
/diagnostics                    diagnostic_msgs/DiagnosticArray  reliable, keep last 10, volatile
=============================== ================================ =====================================

Policy and weights are latched (transient local) so that a late subscriber gets the current
ones. Every refused input is counted on /diagnostics as ``rejected/<input>/<reason>``.

Lifecycle (``/learner/change_state``, ``/learner/get_state``, the standard lifecycle services):

* configure: the task, the facade (model file and journal loaded), subscriptions, publishers
  and timers; diagnostics start.
* activate: control (commands and plans) and learning (w updates) start.
* deactivate: no commands and no w updates; demonstrations are still received, cut and
  journaled, and are learned at the next activation (queued, in order).
* cleanup: entities destroyed, the facade closed (its update process ended); unconfigured.
* shutdown (from any state, and on SIGINT/SIGTERM): as cleanup.

``autostart`` (default true) configures and activates at start, which is the behaviour of the
node before it was managed.

Threads: the executor (single-threaded: rclpy's multi-threaded one costs more per message than
the callbacks themselves) only runs light callbacks -- input conversion and validation, and a
control tick that hands the current time to the planning thread. The camera's ticks answer
frames chosen by header stamp (each sequence's first, then one every 1/control_rate s of stamps;
``aioc_ros/online/ticks.py``), queued by the facade as their frames are joined; with
``control_trigger`` 'input' (the default) the input that queues one starts the tick at once,
with 'timer' a free-running timer does (the frame then waits up to one timer period). Inputs
without a frame stream (navigation's poses, a camera steered by game states alone) tick by the
node clock of their arrival. Planning (a receding-horizon solve) runs on its own thread, answers
every queued tick in stamp order and publishes from there (a tick requested while it is busy is
counted as an overrun; a queued one is still answered, late), so input callbacks never wait for
a solve. w updates run on
a third thread fed by a queue, so learning never blocks the executor or the control loop.
"""
from __future__ import annotations

import queue
import sys
from collections import deque
import threading
import time
from pathlib import Path
from typing import Any, Optional

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.srv import ChangeState
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64MultiArray

import msg_adapters as ma
from aioc_ros.online import UpdateAbandoned
from aioc_ros.online.store import check_state_folder
from aioc_ros.online.ticks import InputTicks
from aioc_ros.nodes.ports import get_port
# (re-exported: tests, benchmarks and the main jobs take the node's profiles from here)
from aioc_ros.nodes.qos import QOS_INPUT, QOS_LATCHED, QOS_MARKER, QOS_OUTPUT  # noqa: F401

# The name of the learner's status in /diagnostics (what clients look up).
STATUS_NAME = 'learner: aioc'

PACKAGE = 'aioc_ros'
CONFIG_NAME = 'learner.yaml'          # the camera's; a port names its own (config_name)

def _float_range(lo: float, hi: float) -> list:
    return [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]


def _int_range(lo: int, hi: int) -> list:
    return [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]


# Parameters of every task: name: (default, description, range, read_only). The task's own
# come from its port.
COMMON_PARAMETERS = {
    'task': ('camera', "the body the node drives: 'camera', 'navigation', or a task registered "
             "in the 'aioc_ros.tasks' entry-point group (with a port in 'aioc_ros.node_ports')",
             None, True),
    'autostart': (True, 'configure and activate at start (false: wait for the lifecycle '
                  'services)', None, True),
    'state_file': ('', "model file (.npz: w, accumulator, settings), saved after each update; "
                   "the demonstrations are journaled in <state_file minus .npz>.journal/ as "
                   "they close; both reloaded on configure; '' = no persistence", None, True),
    'journal_max_mb': (256.0, 'MB on disk the journal keeps (live entries and compressed '
                       'archive segments); beyond it the oldest archived demonstrations are '
                       'removed, never one in the learning set or not yet learned; 0 = no limit',
                       (0.0, 1e7), True),
    'record': ('', "MCAP file recording what the node receives and publishes; '' = off", None, True),
    'record_clock': ('node', "time base of the recording: 'node' (the node's clock: with "
                     "use_sim_time the bag's time, and nothing is written before the first "
                     "/clock) or 'system' (every message at its receive time on the system "
                     "clock, as ros2 bag record does by default)", None, True),
    'policy_period': (1.0, 'seconds between /learner/policy messages (a policy is H x S x A '
                      'values)', (0.0, 3600.0), False),
    'diagnostics_period': (1.0, 'seconds between /diagnostics messages', (0.05, 3600.0), False),
    'settle_after_s': (10.0, 'seconds without a new demonstration after which the node settles: '
                       'a last choice of settings and a fit on every demonstration (the '
                       'seconds decide when, never what is learned)', (0.0, 86400.0), False),
    'control_trigger': ('input', "what starts a control tick: 'input' (the input that completes "
                        "a frame a tick answers, chosen by stamp, or for inputs without frames "
                        "the first one due by the node clock: the plan answers it at once) or "
                        "'timer' (a free-running timer at control_rate: the input waits up to "
                        "one period)",
                        None, False),
}
CONTROL_TRIGGERS = ('input', 'timer')
RECORD_CLOCKS = ('node', 'system')
RECORD_HOLD = 1000         # messages held for the recording until the first /clock
_OK, _FAIL = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE


def _check_common(changes: dict) -> Optional[str]:
    """The reason a change of the common parameters is refused, or None."""
    trigger = changes.get('control_trigger', CONTROL_TRIGGERS[0])
    if trigger not in CONTROL_TRIGGERS:
        return f'control_trigger: expected one of {CONTROL_TRIGGERS}, got {trigger!r}'
    clock = changes.get('record_clock', RECORD_CLOCKS[0])
    if clock not in RECORD_CLOCKS:
        return f'record_clock: expected one of {RECORD_CLOCKS}, got {clock!r}'
    return None


def find_config(name: str = CONFIG_NAME) -> Optional[str]:
    """config/<name>: installed share (ament index) first, then the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory
        path = Path(get_package_share_directory(PACKAGE)) / 'config' / name
        if path.is_file():
            return str(path)
    except Exception:        # PackageNotFoundError, or no AMENT_PREFIX_PATH (ros-on-pip.md)
        pass
    path = Path(__file__).resolve().parents[2] / 'config' / name
    return str(path) if path.is_file() else None


class LearnerNode(LifecycleNode):
    """Lifecycle, threads, diagnostics, weights and policy around one task's port and facade."""

    def __init__(self, **kwargs):
        super().__init__('learner', **kwargs)
        for name, (default, description, bounds, read_only) in COMMON_PARAMETERS.items():
            self.declare_described(name, default, description, bounds, read_only)
        reason = _check_common({k: self._param(k) for k in ('control_trigger', 'record_clock')})
        if reason is not None:
            raise ValueError(f'learner: {reason}')
        self.task_name = self._param('task')
        self.port = get_port(self.task_name)(self)      # declares the task's parameters
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        self.online: Any = None
        self.recorder = None
        self._record_clock = None
        self.recording_skipped = 0     # pushed out of the hold before the first /clock
        self._entities: list = []
        self._active = threading.Event()
        self._stop = threading.Event()
        self._counts_lock = threading.Lock()
        self._received: dict = {}
        self._configure_error: Optional[BaseException] = None
        self._refuse_unavailable_transitions()
        if self._param('autostart'):
            if self.trigger_configure() != _OK:
                raise self._configure_error or RuntimeError('learner: configure failed')
            if self.trigger_activate() != _OK:
                raise RuntimeError('learner: activate failed')
        else:
            self.get_logger().info(f'learner waiting (task {self.task_name}, autostart false): '
                                   'configure and activate through /learner/change_state')

    # -- lifecycle -------------------------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self._configure()
        except Exception as e:                 # refused parameters, an unreadable map...
            self._configure_error = e
            self.get_logger().error(f'configure failed: {e}')
            self._release()
            return _FAIL
        return _OK

    def _configure(self) -> None:
        self._stop.clear()
        state_file = self._param('state_file')
        if state_file:          # refused at once, not at the first demonstration it would lose
            check_state_folder(state_file)
        self.online = self.port.make_online(state_file)
        self.online.set_journal_budget(self._param('journal_max_mb'))
        for level, message in self.online.load_messages:
            self.log('info' if level == 'info' else 'error', message)
        if self.online.persistence['status'] != 'off':
            self.get_logger().info(f'state {self.online.persistence["status"]}: '
                                   f'{self.online.persistence["detail"]}')
        record = self._param('record')
        if record:
            from aioc_ros.data.recording import McapRecorder
            self.recorder = McapRecorder(record)
            self.recording_skipped = 0
            self._record_held: deque = deque(maxlen=RECORD_HOLD)
            self._record_clock = (self.get_clock() if self._param('record_clock') == 'node'
                                  else Clock(clock_type=ClockType.SYSTEM_TIME))
        self._received = {k: 0 for k in self.port.received_keys}
        self._last_input_wall: Optional[float] = None
        self._input_ticks = InputTicks()
        # Read on every input: kept here, refreshed when the parameter changes.
        self._trigger = self._param('control_trigger')
        self._last_policy_time = -1e18
        self._overruns = 0
        self.callback_group = MutuallyExclusiveCallbackGroup()   # one executor thread anyway
        self.port.create_entities()
        self.policy_pub = self.publisher(Float64MultiArray, '/learner/policy', QOS_LATCHED)
        self.weights_pub = self.publisher(Float64MultiArray, '/learner/weights', QOS_LATCHED)
        self.diagnostics_pub = self.publisher(DiagnosticArray, '/diagnostics', QOS_OUTPUT)
        self.control_timer = self.create_timer(1.0 / self.online.config.control_rate,
                                               self._on_control,
                                               callback_group=self.callback_group)
        # Diagnostics on the steady clock: with use_sim_time and no /clock yet (before a bag
        # plays) the node clock stands still, and a silent node would look dead.
        self.diagnostics_timer = self.create_timer(self._param('diagnostics_period'),
                                                   self._on_diagnostics,
                                                   callback_group=self.callback_group,
                                                   clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._entities += [self.control_timer, self.diagnostics_timer]
        self._tick_lock = threading.Lock()
        self._tick_event = threading.Event()
        self._tick: Optional[tuple] = None
        self._planner_thread = threading.Thread(target=self._plan_loop, name='aioc-control',
                                                daemon=True)
        self._planner_thread.start()
        self._work: queue.Queue = queue.Queue()
        self._settling = False
        self._worker = threading.Thread(target=self._work_loop, name='aioc-learning', daemon=True)
        self._worker.start()
        self._publish_weights()
        c = self.online.config
        horizon = c.horizon or "the task's"
        self.get_logger().info(
            f'learner up (task {self.task_name}): {c.control_rate:g} Hz control, '
            f'H={horizon} steps, {len(self.online.learner.sequences)} demonstrations, config '
            f'{find_config(self.port.config_name)}')

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        discard = getattr(self.online, 'discard_ticks', None)
        if discard is not None:
            discard()       # frames queued while inactive: not answered late at activation
        self._active.set()
        return _OK

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active.clear()
        return _OK

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        return _OK

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        return _OK

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        return _OK

    def _refuse_unavailable_transitions(self) -> None:
        """Answer failure to a change_state request for a transition the current state does
        not have: rclpy 7.1's own handler raises out of the executor then (RCLError from
        ``trigger_transition_by_id``), which ends the node. The handler is wrapped through
        the public ``Node.services`` and ``Service.callback``."""
        for service in self.services:
            if service.srv_type is ChangeState:
                service.callback = self._guarded_change_state(service.callback)

    def _guarded_change_state(self, handler):
        def change_state(request, response):
            try:
                return handler(request, response)
            except RuntimeError as e:       # rclpy's RCLError: no such transition from here
                self.log('warn', f'lifecycle: transition {request.transition.id} '
                                 f'{request.transition.label!r} refused: {e}')
                response.success = False
                return response
        return change_state

    @property
    def active(self) -> bool:
        return self._active.is_set()

    def _release(self) -> None:
        """Stop the threads (an update in progress is abandoned, a save finishes: it is atomic
        either way), destroy the entities, close the facade and the recording. Idempotent."""
        self._active.clear()
        self._stop.set()
        if getattr(self, '_planner_thread', None) is not None:
            self._planner_thread.join(timeout=5.0)
            self._planner_thread = None
        if self.online is not None:
            self.online.close()
        if getattr(self, '_worker', None) is not None:
            self._work.put(None)
            self._worker.join(timeout=10.0)
            self._worker = None
        for entity in reversed(self._entities):
            self._destroy(entity)
        self._entities = []
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None
        self.online = None

    def _destroy(self, entity) -> None:
        kind = type(entity).__name__
        if kind == 'Subscription':
            self.destroy_subscription(entity)
        elif kind == 'Publisher':
            self.destroy_publisher(entity)
        elif kind == 'Timer':
            self.destroy_timer(entity)

    # -- entities for the ports ------------------------------------------------------------

    def subscription(self, msg_type, topic: str, callback, qos, with_arrival: bool = False):
        """A subscription in the node's callback group, destroyed at cleanup. With
        ``with_arrival``, ``callback(msg, arrival)`` also gets the time the middleware received
        the message (:func:`msg_adapters.received_seconds`): the order inputs of different
        topics came in, which the executor's queues do not keep."""
        if with_arrival:
            def take(msg, info, callback=callback):
                callback(msg, ma.received_seconds(info))
        sub = self.create_subscription(msg_type, topic, take if with_arrival else callback, qos,
                                       callback_group=self.callback_group)
        self._entities.append(sub)
        return sub

    def publisher(self, msg_type, topic: str, qos):
        """A publisher destroyed at cleanup."""
        pub = self.create_publisher(msg_type, topic, qos)
        self._entities.append(pub)
        return pub

    # -- parameters ------------------------------------------------------------------------

    def declare_described(self, name: str, default, description: str, bounds,
                          read_only: bool) -> None:
        """Declare with a description and a range; bounds 'auto' = dynamically typed (a
        number or the string 'auto')."""
        d = ParameterDescriptor(description=description, read_only=read_only)
        if isinstance(default, tuple):
            default = list(default)
        if bounds == 'auto':
            d.dynamic_typing = True
        elif bounds is not None and not isinstance(default, bool):
            if isinstance(default, int):
                d.integer_range = _int_range(*bounds)
            elif isinstance(default, float):
                d.floating_point_range = _float_range(*bounds)
        self.declare_parameter(name, default, d)

    def _param(self, name: str):
        return self.get_parameter(name).value

    def _on_set_parameters(self, params) -> SetParametersResult:
        """Refuse a change that makes the configuration inconsistent (with the reason)."""
        changes = {p.name: p.value for p in params}
        reason = _check_common(changes) or self.port.check_parameters(changes)
        return SetParametersResult(successful=reason is None, reason=reason or '')

    def _after_set_parameters(self, params) -> None:
        """Rebuild the learner model (dynamics, planner) from the accepted parameters."""
        names = {p.name for p in params}
        if 'control_trigger' in names:
            self._trigger = self._param('control_trigger')
        if self.online is None:               # unconfigured: taken at the next configure
            return
        self.port.reconfigure(names)
        if 'diagnostics_period' in names:
            self.diagnostics_timer.timer_period_ns = int(1e9 * self._param('diagnostics_period'))
        self.control_timer.timer_period_ns = int(1e9 / self.online.config.control_rate)
        self.get_logger().info(f'parameters changed: {sorted(names)}; learner model rebuilt')

    # -- inputs (called by the ports) ------------------------------------------------------

    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def record(self, topic: str, msg) -> None:
        """Write ``msg`` to the recording at the time of ``record_clock``. On the node's clock
        with use_sim_time the time is 0 until the first /clock: what arrives before it (a bag's
        first marker, say) is held, the newest ``RECORD_HOLD`` messages, and written at the
        first clock time, so that one recording does not span from 0 to the bag's epoch time
        (messages pushed out of the hold are counted in ``recording/skipped_before_clock``)."""
        if self.recorder is None:
            return
        t = self._record_clock.now().nanoseconds
        data = (topic, ma.type_name(msg), serialize_message(msg))
        if t == 0:
            with self._counts_lock:
                if len(self._record_held) == self._record_held.maxlen:
                    self.recording_skipped += 1
                self._record_held.append(data)
            return
        if self._record_held:
            with self._counts_lock:
                held, self._record_held = list(self._record_held), deque(maxlen=RECORD_HOLD)
            for item in held:
                self.recorder.write(*item, t)
        self.recorder.write(*data, t)

    def count(self, key: str) -> None:
        with self._counts_lock:
            self._received[key] = self._received.get(key, 0) + 1

    def received_as(self, key: str, topic: str, msg, convert):
        """Count and record ``msg``, then convert it; None (counted as rejected under ``key``)
        when it does not convert."""
        self.count(key)
        self.record(topic, msg)
        try:
            return convert(msg)
        except ma.AdapterError as e:
            self.online.reject(key, e.reason)
            return None

    def input_arrived(self, tick: bool = True, queued: bool = False) -> None:
        """A control input arrived (the command latency is measured from here).

        With ``control_trigger`` 'input', it starts the control tick: at once when the facade
        has queued ticks (``queued``: frames chosen by stamp, the camera's), else when one is
        due by the node clock (``tick``: the port's say whether this input completes what a
        plan needs, e.g. the camera's game state when no operator streams)."""
        wall = time.perf_counter()
        self._last_input_wall = wall
        if self._trigger != 'input':
            return
        if queued or (tick and self._input_ticks.due(self.now(),
                                                     1.0 / self.online.config.control_rate)):
            self._request_tick(time.monotonic(), wall)

    # -- control ---------------------------------------------------------------------------

    def _on_control(self) -> None:
        """Control timer (executor thread): close finished sequences, and with
        ``control_trigger`` 'timer' hand the time to the planning thread."""
        now = time.monotonic()
        self._queue_finished(now)
        if self._trigger == 'timer':
            self._request_tick(now, self._last_input_wall)

    def _request_tick(self, now: float, input_wall: Optional[float]) -> None:
        if not self.active:
            return
        with self._tick_lock:
            if self._tick is not None:
                self._overruns += 1       # the previous plan is still being solved
            self._tick = (now, input_wall)
        self._tick_event.set()

    def _plan_loop(self) -> None:
        while not self._stop.is_set():
            if not self._tick_event.wait(0.2):
                continue
            with self._tick_lock:
                tick, self._tick = self._tick, None
                self._tick_event.clear()
            if tick is None or not self.active:
                continue
            try:
                self._control(*tick)
            except Exception as e:            # never let the control loop die
                self.log('error', f'control tick failed: {e}')

    def _control(self, now: float, input_wall: Optional[float]) -> None:
        # Every queued tick, oldest first (a facade without a queue answers one per tick).
        pending = getattr(self.online, 'pending_ticks', None)
        while True:
            cmd = self.online.control(now)
            if cmd is None:
                return
            if self.port.publish_command(cmd):
                recv = getattr(cmd, 'recv', None)
                if recv is not None:          # from the arrival of the frame it answers
                    self.online.note_latency(time.monotonic() - recv)
                elif input_wall is not None:
                    self.online.note_latency(time.perf_counter() - input_wall)
                period = self._param('policy_period')
                if cmd.fresh and period > 0 and now - self._last_policy_time >= period:
                    self._last_policy_time = now
                    policy = ma.policy_to_msg(cmd.plan.policy)
                    if self.publish(self.policy_pub, policy):
                        self.record('/learner/policy', policy)
            if pending is None or not pending() or not self.active or self._stop.is_set():
                return
            now = time.monotonic()

    def log(self, level: str, message: str) -> None:
        """Log from a worker thread, unless the context has ended (the log would go to /rosout
        through an invalid publisher: 'Failed to publish log message to rosout')."""
        if not self.context.ok():
            return
        # One call line per severity: rclpy's logger keys its state by the calling line and
        # raises ValueError when one line logs at another severity than before.
        logger = self.get_logger()
        if level == 'error':
            logger.error(message)
        elif level == 'warn':
            logger.warning(message)
        else:
            logger.info(message)

    def publish(self, publisher, msg) -> bool:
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
                self.log('info', f'accepted {seq.name} ({len(seq)} frames): journal entry '
                                 f'{entry}')
            self._work.put(seq)

    def _on_diagnostics(self) -> None:
        # Also here (steady clock): after a bag ends, sim time stops and so does the control
        # timer, but the last sequence still has to be closed and learned.
        self._queue_finished(time.monotonic())
        self.online.retry_writes()          # what a full disk held back, once space returns
        status = self.online.status()
        with self._counts_lock:
            received = dict(self._received)
        level, message = 'ok', 'learning' if self.online.config.learn else 'learning paused'
        if not self.active:
            message = 'inactive: demonstrations journaled, no commands, no updates'
        if status.get('disk_error'):
            level, message = 'error', (
                f'disk: {status["disk_error"]}; {status["journal_unwritten"]} accepted '
                f'demonstrations held in memory until they can be written'
                + (', model file not saved' if self.online.save_pending else ''))
        elif self.online.persistence['status'] == 'corrupt':
            level, message = 'warn', 'state file was unreadable and moved aside'
        elif status.get("journal_set_aside"):
            level, message = 'warn', f'journal: {status["journal_set_aside"]} entries did not ' \
                                     f'load and were set aside'
        elif status.get("solver_failures"):
            level, message = 'warn', f'{status["solver_failures"]} solver failures (last good ' \
                                     f'policy kept)'
        pending = self._work.unfinished_tasks
        values = {'task': self.task_name, 'active': self.active,
                  **{f'received/{k}': v for k, v in received.items()},
                  'pending_updates': pending, 'control_overruns': self._overruns,
                  **status}
        # Settled: nothing queued or open, every demonstration learned, the last choice on all.
        values['learning/settled'] = bool(status.get('learning/settled')) and pending == 0 \
            and not status.get('open_sequence_frames') and not self._settling
        if self.recorder is not None:
            values.update({'recording/messages': self.recorder.count,
                           'recording/skipped_before_clock': self.recording_skipped,
                           'recording/undecodable': self.recorder.undecodable})
        msg = ma.diagnostic_array(self.now(), [
            ma.diagnostic_status(STATUS_NAME, level, message, values,
                                 hardware_id=self.port.hardware_id)])
        if self.publish(self.diagnostics_pub, msg):
            self.record('/diagnostics', msg)

    # -- learning --------------------------------------------------------------------------

    def _work_loop(self) -> None:
        """The learning thread: the schedule of :mod:`aioc_ros.online.schedule`. Sequences that
        queued up during an update are learned by one update at the newest count (each fit is
        a function of its prefix: skipping the counts in between changes nothing after); when
        no demonstration has come for ``settle_after_s`` the node settles (a last choice and
        fit on all of them). Seconds decide only when that work starts."""
        # Learning waits for activation (demonstrations queue up while inactive).
        while not self._active.wait(0.2):
            if self._stop.is_set():
                return
        # First what the saved model had not learned of the journal (a crash during an update).
        pending = self.online.relearn_pending
        if pending:
            self._update(self.online.relearn, f'{pending} journaled demonstrations to relearn')
        last = time.monotonic()
        while True:
            try:
                batch = [self._work.get(timeout=0.2)]
            except queue.Empty:
                if self._stop.is_set():
                    return
                quiet = time.monotonic() - last >= self._param('settle_after_s')
                if quiet and self.active and not self.online.settled:
                    self._settling = True
                    try:
                        self._update(self.online.settle, 'settled')
                    finally:
                        self._settling = False
                continue
            # Sequences that queued up during the last update are learned in one update.
            while True:
                try:
                    batch.append(self._work.get_nowait())
                except queue.Empty:
                    break
            stop_after = batch[-1] is None
            batch = [b for b in batch if b is not None]
            while batch and not self._active.is_set() and not self._stop.is_set():
                self._active.wait(0.2)          # deactivated: keep them for the activation
            try:
                if batch and not self._stop.is_set():
                    self._update(lambda: self.online.learn(batch), batch[-1].name)
            finally:
                for _ in range(len(batch) + int(stop_after)):
                    self._work.task_done()
            last = time.monotonic()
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
            self.log('error', f'w update failed ({what}): {e}')
            return
        selection = getattr(report, 'selection', None)
        if selection is not None:
            self.log('info', self.port.selection_message(selection))
        if report is not None and self._publish_weights():
            self.log(
                'info', f'{what}: {report.steps} steps over {report.demonstrations_used}/'
                f'{report.demonstrations_total} demonstrations in {report.seconds:.2f} s, '
                f'|g|={report.gradient_norm:.3g}')

    def _publish_weights(self) -> bool:
        msg = ma.weights_to_msg(self.online.learner.current_weights())
        if not self.publish(self.weights_pub, msg):
            return False
        self.record('/learner/weights', msg)
        return True

    def destroy_node(self) -> None:
        """Release everything (as cleanup), then the node."""
        self._release()
        super().destroy_node()


def task_from_args(argv: list) -> str:
    """The ``task`` parameter of a command line (``-p task:=X``, or a ``--params-file`` that
    sets it, as ``ros2 launch`` passes parameters), else 'camera': it picks the YAML file loaded
    before the command line. The last one given wins, as in rclpy."""
    task = 'camera'
    for k, a in enumerate(argv):
        nxt = argv[k + 1] if k + 1 < len(argv) else ''
        if a in ('-p', '--param') or a.startswith('--param='):
            item = a[len('--param='):] if a.startswith('--param=') else nxt
            name, sep, value = item.partition(':=')
            if sep and name == 'task':
                task = value
        elif a == '--params-file':
            task = _task_in_params_file(nxt) or task
    return task


def _task_in_params_file(path: str) -> Optional[str]:
    try:
        import yaml
        with open(path) as f:
            doc = yaml.safe_load(f) or {}
    except Exception:        # unreadable or not YAML: rclpy reports it when it parses it
        return None
    found = None
    for entry in doc.values() if isinstance(doc, dict) else ():
        params = entry.get('ros__parameters') if isinstance(entry, dict) else None
        if isinstance(params, dict) and 'task' in params:
            found = str(params['task'])
    return found


def _argv_with_config(args: Optional[list]) -> list:
    """argv with the task's YAML (config/learner.yaml for the camera, config/navigation.yaml
    for navigation) loaded first, so command-line parameters override it."""
    argv = list(sys.argv if args is None else args)
    try:
        config = find_config(get_port(task_from_args(argv)).config_name)
    except ValueError:        # an unknown task: the node says so when it reads the parameter
        config = None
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
