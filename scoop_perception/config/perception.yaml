# Parameters of the perception nodes (apply after scoop_description/config/cell.yaml, which
# carries the cell geometry: cell.T_tray_camera, cell.T_tray_measure, tray.size, scoop.width).
/scoop_capture:
  ros__parameters:
    color_topic: /camera/camera/color/image_raw
    depth_topic: /camera/camera/aligned_depth_to_color/image_raw   # 16UC1 mm or 32FC1 m
    camera_info_topic: /camera/camera/color/camera_info
    sync.tolerance: 0.015        # s, largest colour-depth stamp difference of a pair (< half a frame period)
    sync.queue_size: 10          # unpaired images kept per stream
    sync.max_age: 1.0            # s, unpaired images this far behind the newest are dropped
    capture.timeout: 5.0         # s, default wait for a fresh pair (a loaded 2-core machine can stall the camera stream)
    capture.max_age: 0.0         # s, accept a pair completed this long before the request; 0 = only newer
    history_size: 20             # observations latched on ~/observation and held by id
    frame_id: ""                 # empty = the colour image's frame_id
    sensor_qos: reliable         # or best_effort (matches best-effort camera publishers too)

/scoop_patches:
  ros__parameters:
    observation_topic: /scoop_capture/observation
    cache_size: 20
    lookup_wait: 1.0             # s, wait for an id still in flight on observation_topic
    patch.extent_px: 64.0        # source px along the drag (~0.12 m on the terrain at 0.9 m)
    patch.width_px: 64.0         # source px across the drag
    patch.back_px: 8.0           # source px behind the scoop start
    patch.out_px: 32             # output patch side
    patch.surface_window_px: 5   # median window for the start surface depth
    height_map.resolution: 0.005 # m, tray height map for surface_z
    max_patches: 20000

/scoop_volume:
  ros__parameters:
    observation_topic: /scoop_capture/observation
    cache_size: 20
    lookup_wait: 1.0
    capture_service: /scoop_capture/capture
    capture_timeout: 10.0        # s, wait for the capture node (one fresh pair; generous for loaded machines)
    calibrate.frames: 3          # depth frames averaged for the empty reference
    # The bowl interior in the scoop_tip frame (x along the blade from the flange, origin at
    # the cutting edge): 0.10 m long behind the edge, scoop.width wide.
    opening.x_min: -0.10
    opening.x_max: 0.0
    opening.y_min: -0.04
    opening.y_max: 0.04
    opening.resolution: 0.002    # m
    opening.z_min: -0.05         # m, heights kept (below: terrain past the rim)
    opening.z_max: 0.15          # m (above: the arm)
    opening.wall_band: 0.0015    # m, band along the edge ignored (walls' inner faces)
    opening.min_observed_fraction: 0.5
