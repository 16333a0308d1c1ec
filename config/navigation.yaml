# Parameters of the AIOC learner node with task: navigation (aioc_ros/nodes/learner.py, port
# aioc_ros/nodes/ports/navigation.py). The node loads this file first when started with
# `-p task:=navigation` (share/aioc_ros/config from an install, else the source tree);
# `--ros-args -p name:=value` overrides it. Write floats as floats (0.0, not 0): a parameter's
# type is fixed by its default.
/**:
  ros__parameters:
    task: navigation              # read-only: the port and the task
    autostart: true               # configure and activate at start; false: wait for /learner/change_state
    # the navigation task (aioc_ros/tasks/navigation.py); a change rebuilds the learner model
    navigation:
      size: 9                     # N: the map is N x N cells (read-only)
      p_demonstrator: 1.0         # matching probability p_m of the demonstrator's moves
      p_learner: 1.0              # the learner robot's own p_m (its slip is 1 - p_m)
      horizon: 0                  # steps of a demonstration / plan; 0: 2 (N - 1) + 1
      resolution: 1.0             # m per cell before a map arrives
      origin_x: 0.0
      origin_y: 0.0
      occupied_threshold: 65      # occupancy >= this is a learner obstacle (nav2's occupied_thresh)
      unknown_is_obstacle: false  # -1 cells: free
    step_rate: 10.0               # Hz of the task steps (the bags' pose rate): stamps of plan poses
    # control: receding-horizon plans from the learner's pose (/learner/pose)
    control_rate: 10.0            # Hz: /learner/plan, /learner/next_waypoint
    control_trigger: input        # a tick on the first input when due; 'timer': free-running timer
    horizon: 0                    # steps planned ahead; 0 = the task's horizon
    plan_tol: 0.001
    stale_s: 0.5
    # demonstrations (cut at begin/end markers, a silence, or a new setting)
    gap_s: 0.5
    marker_grace_s: 0.25
    min_frames: 2
    max_frames: 1200              # a longer one is cut into parts (2 min at 10 Hz; counted)
    max_sequence_s: 120.0         # and one whose stamps span longer (s; 0 = no limit; counted)
    max_demonstrations: 200
    min_stamp_interval: 0.002
    join_wait_s: 0.25             # s; frames wait this long for a setting stamped before them
    # learning: w re-solved over the set by the one-LP fit after each demonstration
    learn: true
    lp_bound: auto                # box |w_k| <= C, or auto (chosen by validation)
    lp_max_iter: 60
    solve_tol: 0.001
    selection_bounds: [1.0, 3.0, 10.0, 30.0]
    selection_from: 3
    # persistence, recording, publishing
    state_file: ''
    record: ''
    policy_period: 1.0
    diagnostics_period: 1.0
