# /scoop_mission defaults: the paper's deployment grid and decision maker (RSS 2023, Sec. VI-C).
scoop_mission:
  ros__parameters:
    default_policy: codega-ucb          # codega-ucb | greedy | vol-max
    default_gamma: 2.0                  # UCB: mean + gamma * std
    max_plan_tries: 100                 # planning requests per attempt, down the ranking (next best on failure)
    max_screen_tries: 2000              # distinct scoop paths in one ~/plan_first request per attempt
    screen_plans: true                  # one ~/plan_first request (screen + plan in the trajectory node)
    grid.x_count: 15                    # 15 x 3 cm
    grid.x_step: 0.03
    grid.y_count: 12                    # 12 x 2 cm
    grid.y_step: 0.02
    grid.center: [0.0, 0.0]             # tray frame, m
    grid.yaw_count: 8                   # 45 deg apart
    grid.depths: [0.03, 0.04666666666666667, 0.06333333333333334, 0.08]
    grid.stiffnesses: [0, 1]            # soft, hard
    grid.tray_margin: 0.02              # every sweep stays 2 cm inside the walls
    models.codega_ucb: ""               # scorer's default model
    models.greedy: ""                   # non-adaptive: the default model's mean, no support set
    timeouts.capture: 15.0
    timeouts.patches: 30.0
    timeouts.score: 60.0
    timeouts.plan: 15.0
    timeouts.execute: 180.0
    timeouts.measure: 30.0
