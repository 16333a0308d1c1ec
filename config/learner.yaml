# Parameters of the AIOC learner node (aioc_ros/nodes/learner.py); every one is declared with a
# description and a range, and a change at run time is validated (a bad value is refused with a
# reason). The node loads this file first (share/aioc_ros/config from an install, else the
# source tree); `--ros-args -p name:=value` overrides it.
/**:
  ros__parameters:
    task: camera                  # read-only; config/navigation.yaml is the navigation task's file
    autostart: true               # configure and activate at start; false: wait for /learner/change_state
    # control: receding-horizon plans of the learner camera
    control_rate: 10.0            # Hz: commands on /camera/pan_command, plans on /camera/planned_trajectory
    control_trigger: input        # a tick starts on the first input when due (every 1/control_rate s); 'timer': free-running timer
    horizon: 30                   # frames planned ahead (0.5 s at 60 Hz)
    frame_rate: 60.0              # Hz of the learner's decision steps (the data's frames), read-only
    plan_tol: 0.01                # relative certified gap of each plan (1e-3: the same commands, 5x the solve time)
    stale_s: 0.5                  # no plan from a game state older than this (s)
    # Settings chosen from the data ('auto', docs/learner-node.md): at selection_from demonstrations
    # and at each doubling of their count, w is fitted on the earlier ones and the node's control is
    # simulated on the later third; the candidates of least executed pan error are used. A number
    # (or 'hold'/'ridge') fixes a setting; the others are still chosen.
    game_state_window: auto       # frames of the causal mean of X the features use (1 = X_t, the paper), or auto
    game_forecast: auto           # X over the horizon: hold (latest X), ridge (learned from the demonstrations), or auto
    start_at_operator: true       # Adv_SL: each sequence starts the camera at the operator's first pan
    # the learner camera's embodiment (rebuilds the learner model when changed)
    max_speed: 2                  # deg per frame
    max_accel: 0                  # deg per frame^2, 0 = no limit
    slip: 0.0                     # probability that the camera keeps its velocity instead of the command
    pan_min: -30
    pan_max: 30
    learner_model: parameters     # or 'observed': slip estimated from /camera/joint_states transitions
    model_min_transitions: 120
    # demonstrations
    joint_name: camera_pan        # read-only
    gap_s: 0.5                    # silence that ends a sequence (s); markers cut sequences too
    marker_grace_s: 0.25          # frames still accepted after an 'end' marker (s)
    min_frames: 30                # shorter sequences are dropped (counted)
    max_frames: 7200              # a longer one is cut into parts (2 min at 60 Hz; counted)
    max_sequence_s: 120.0         # and one whose stamps span longer (s; 0 = no limit; counted)
    max_demonstrations: 200       # the set keeps the newest
    pan_tolerance_deg: 0.5        # |pan| > 30 deg + this is rejected
    min_stamp_interval: 0.002     # s; header stamps closer than this are a burst (8x the 60 Hz rate)
    join_tolerance_s: 0.008       # s; an operator frame and a /game/presence stamped this close are one frame
    join_wait_s: 0.25             # s; the first of the two waits this long for the other, then is refused
    # learning after each new demonstration
    learn: true
    steps_per_demonstration: 2
    batch_size: 4                 # the newest demonstration + a random sample of earlier ones
    step_size: 0.5                # AdaGrad base step
    l2: 0.0
    solve_tol: 0.001
    max_strategies: 20
    update_method: lp             # w re-solved over the whole set by the core's one-LP fit; 'subgradient': online Algorithm 2 steps (cheaper per update, far from the minimiser after a few: README)
    lp_bound: auto                # box |w_k| <= C of the one-LP fit, or auto
    lp_max_iter: 60               # its pricing rounds
    selection_windows: [1, 10, 30, 60, 120]   # candidates of game_state_window: X_t, 1/6, 1/2, 1, 2 s
    selection_bounds: [1.0, 3.0, 10.0, 30.0]  # candidates of lp_bound: half-decades (write them as floats)
    selection_from: 3             # first selection at this many demonstrations (then 6, 12, 24, ...)
    selection_forecasts: 0        # ridge forecast structures (best by forecast error of X first) re-scored by the executed pan error, each at its penalty and x10 either side; 0: forecast error alone (2 measured: no consistent gain, docs/main-job.md)
    selection_growth: 2           # times each candidate grid grows beyond an edge the choice sits on (windows x2, bounds one step further)
    selection_tie_se: 1.0         # bounds within this many standard errors of the best are tied: the smaller box wins (0: the lowest loss)
    selection_sweeps: 1           # passes of the coordinatewise search (window+forecast, then box); 2: windows compared again at the chosen box
    # persistence, recording, publishing
    state_file: ''                # e.g. ~/.ros/aioc_learner.npz (+ aioc_learner.journal/); '' = off
    record: ''                    # MCAP file of everything received and published; '' = off
    policy_period: 1.0            # s between /learner/policy messages
    diagnostics_period: 1.0       # s between /diagnostics messages
    settle_after_s: 10.0          # s without a new demonstration, then a last choice and fit on all of them (learning/settled on /diagnostics)
