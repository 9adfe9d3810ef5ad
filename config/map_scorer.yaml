# map_scorer parameters, in the ROS 2 parameter-file format. The live node reads this file
# with `--ros-args --params-file config/map_scorer.yaml`, and `map_scorer replay
# --params-file` reads the same one, so live and replayed runs are configured alike.
# Every value below is the default. A comment block above a key starts with the parameter's
# unit in brackets, e.g. `[s]`, when it has one. The parameters themselves, with their types,
# defaults and units, are defined once in src/params/table.rs; tests/params_table.rs fails
# when this file and that table disagree.
map_scorer:
  ros__parameters:
    # ---- inputs (the node subscribes to these; replay reads them from bags) ----
    # Relative names resolve under the node's namespace (`-r __ns:=/robot1` gives
    # /robot1/localisation/pose), as nav2's do; replay, simulate and eval resolve them against
    # the root namespace, so bags hold them as /localisation/....
    # Vehicle pose in the map frame, and its type: geometry_msgs/msg/PoseWithCovarianceStamped
    # (AMCL and most EKF localisers), geometry_msgs/msg/PoseStamped, or nav_msgs/msg/Odometry
    # (robot_localization).
    pose_topic: localisation/pose
    pose_type: geometry_msgs/msg/PoseWithCovarianceStamped
    # map_scorer_msgs/msg/MatchedLandmarks, one per scan.
    matches_topic: localisation/matched_landmarks
    # map_scorer_msgs/msg/LandmarkMap of the prior map (transient_local), or a CSV file
    # (id,x,y,z,class) instead when prior_map_file is set.
    prior_map_topic: map/landmarks
    prior_map_file: ""
    # map_scorer_msgs/msg/LandmarkMap the localiser actually runs on (transient_local), e.g.
    # ~/pruned_map remapped here; "" = the reference map above. Landmarks outside it get no
    # exposure: a pruned landmark the localiser cannot match is not counted as missed.
    localiser_map_topic: ""
    # The vehicle's frame: the sensors' mounts are given in it.
    base_frame: base_link
    # Where the vehicle's pose comes from: topic (pose_topic above; a pose in another frame
    # than map_frame is transformed through /tf), or tf (the pose of base_frame in map_frame
    # at each scan's stamp, for localisers that publish only /tf).
    pose_source: topic
    # [s] How much /tf the transform buffer keeps (statics are kept for ever); a scan whose
    # transforms have not come within this much stamp time is dropped as no_transform.
    tf_cache_s: 10.0
    # ---- the node's own association (with association_source: detections) ----
    # Where each scan's matches come from: localiser (matches_topic: the localiser's
    # MatchedLandmarks) or detections (detections_topic: raw detections, associated by the
    # node with the localiser's map in force from the pose at each scan's stamp, and
    # published on ~/matched_landmarks). Recorded in the state.
    association_source: localiser
    # Raw detections per scan, in the sensor frame (header.frame_id names the sensor).
    detections_topic: perception/detections
    # map_scorer_msgs/msg/Detections or vision_msgs/msg/Detection3DArray.
    detections_type: map_scorer_msgs/msg/Detections
    # Detection3DArray only: the landmark class of each results[0].hypothesis.class_id, as
    # class_id=pole|corner entries; other ids are unknown (agree with any landmark). Default:
    # none (every detection unknown); ROS gives an empty list no type, so it stays commented:
    # detection_classes: ["street_light=pole", "building_corner=corner"]
    # Chi-square gate on a detection's squared Mahalanobis distance (2 degrees of freedom;
    # 9.21 is the 99 % point).
    association_gate_chi2: 9.21
    # [m] The pose's position standard deviation where the pose carries no usable
    # covariance (none, or a zero one).
    pose_sd_xy_m: 0.1
    # [deg] ... and its heading's.
    pose_sd_yaw_deg: 0.5
    # [m] A detection's range noise (detector plus mapping error).
    detection_range_sd_m: 0.1
    # [deg] ... and its bearing noise.
    detection_bearing_sd_deg: 0.5
    # ---- the live node ----
    # Input QoS: reliable, or best_effort for sensor-data localisers.
    input_reliability: reliable
    # [messages] Reader history depth of the inputs: deep, so that bursts (a bag played fast)
    # arrive whole.
    input_queue_depth: 1000
    # [messages] Most messages per input waiting for the pipeline while it is busy (a refit, a
    # loaded machine): falling behind costs latency, never data. Past this the node stops taking
    # from DDS, whose reader holds input_queue_depth more; only past both can messages be lost.
    # /diagnostics shows each input's queue_fill and queue_headroom_s; a warning comes at 25%.
    input_backlog_messages: 100000
    # [s] Republish ~/scored_map during a session with the current model's scores; 0 = only at
    # session end.
    publish_period_s: 0.0
    # [landmarks] Text markers with id and score while the map has at most this many landmarks.
    markers_text_max: 2000
    # [bytes] Largest output message (about). Bigger maps and marker sets go out in parts
    # (ScoredMap/LandmarkMap part and parts fields; several MarkerArrays), so that a reader with
    # default socket buffers (Fast DDS: ~208 KB) is never flooded. The prune_map reply carries
    # the map only when it fits in one part.
    output_part_bytes: 32768
    # [bytes/s] Pace published parts to at most this many bytes per second (0: unpaced). Keep it
    # below what the slowest subscriber takes: rclpy deserialises ScoredMap at ~6 MB/s, and a
    # default rclpy subscriber (KEEP_LAST 10) that falls behind loses parts for good.
    output_rate_bytes_per_s: 3000000
    # Take time from /clock (for `ros2 bag play --clock`).
    use_sim_time: false
    # What ~/save_map writes, comma-separated: csv (pruned_map.csv, the prior-map format)
    # and geojson (pruned_map.geojson and scored_map.geojson, which need the origin below).
    save_map_formats: csv
    # [deg] WGS84 origin of the map frame, taken as east-north-up metres there (for GeoJSON);
    # .nan = not set.
    map_origin_lat: .nan
    # [deg] ... its longitude.
    map_origin_lon: .nan
    # Start Unconfigured and follow the ROS 2 lifecycle (configure, activate, deactivate,
    # cleanup, shutdown through ~/change_state, as nav2's lifecycle_manager drives nodes);
    # false = configured and active at once.
    managed: false
    # [s] /diagnostics decides its level over this much of the running session (ERROR: no
    # prior map; STALE: no input for session_gap_s; WARN: the window's dropped fraction
    # exceeds diagnostics_drop_warn; OK otherwise).
    diagnostics_window_s: 60.0
    # Dropped fraction of the window's inputs above which /diagnostics is WARN.
    diagnostics_drop_warn: 0.01
    # ---- scoring core (Berrio et al., Section III) ----
    # Frame of the prior map and of the vehicle poses.
    map_frame: map
    # [s] A match uses the pose with its exact stamp, or interpolates the two poses that
    # bracket it when both lie within this many seconds of the match stamp.
    match_pose_tolerance_s: 0.2
    # [s] Reorder horizon, in stamp time: a match waits this long for a later pose, then is
    # dropped (counted as no_pose); a pose older than the newest by more than this is dropped
    # (late_pose). Inside the horizon, arrival order never changes the result.
    late_pose_wait_s: 1.0
    # [deg] Width of a bearing bin around a landmark (the paper: 1 degree). Must divide 360.
    bearing_bin_deg: 1.0
    # [m] Radius of the concentration ratio's neighbourhood (the paper: 30 m).
    neighbour_radius_m: 30.0
    # [m] The trajectory within this radius counts for the possible spanned angle and makes
    # the landmark exposed in that session (the paper: 30 m); without sensors, also each
    # scan's reach for the persistence evidence.
    trajectory_radius_m: 30.0
    # sensors (default: none, the paper's reading: one 360-degree sensor at the vehicle's
    # origin reaching trajectory_radius_m, every scan's frame accepted). With sensors, a scan
    # belongs to the sensor whose frame_id is its header.frame_id (a scan of another frame is
    # dropped, counted as unknown_sensor), and what it could have seen is that sensor's
    # footprint at the scan's pose: the persistence evidence, the exposure behind the labels
    # and the possible spanned angle use it. Recorded in the state, which is extended only
    # with the same sensors. ROS gives an empty list no type, so the default stays commented
    # out. Two sensors, named as nav2 names its plugins:
    # sensors: [front_camera, roof_lidar]
    # front_camera:
    #   frame_id: front_camera      # default: the sensor's name
    #   range_m: 25.0               # [m] default 30
    #   min_range_m: 0.5            # [m] default 0
    #   fov_deg: 90.0               # [deg] horizontal, centred on its x axis; default 360
    #   mount: [1.5, 0.0, 0.0]      # [x_m, y_m, yaw_deg] in base_frame (empty: from tf,
    #                               # which this build does not read yet: give it)
    # roof_lidar:
    #   range_m: 60.0
    #   mount: [0.0, 0.0, 0.0]

    # [m] Spacing of each session's decimated trail. The possible spanned angle sweeps the
    # bearing between trail points, so it does not depend on this spacing on straight roads.
    trail_spacing_m: 0.25
    # [s] Consecutive detections further apart than this add no driven distance (the
    # baseline score, distance driven while observing).
    observe_gap_s: 2.0
    # Label = sessions observed / sessions exposed ("exposed"), or / all sessions ("all",
    # the paper's definition; identical when every session drives the whole route).
    label_mode: exposed
    # [s] A gap in pose stamps longer than this ends a session (one drive).
    session_gap_s: 60.0
    # Directory of the state store (sessions, prior map, model). "" = none given: the
    # commands then require --state DIR, which overrides this in any case.
    state_dir: ""
    # The vehicle driving ("" = unnamed). Recorded with every session and part of its key,
    # so that two vehicles' bags of one name and start time stay two sessions when their
    # states are merged (map_scorer state merge).
    vehicle_id: ""

    # ---- score model (Berrio et al., Section III-B; refitted at every session end) ----
    # Predictors of the elastic net, any of: detections, spanned_angle, track_length,
    # detection_area, possible_spanned_angle, concentration_ratio, cr_x_detections.
    # Default: the paper's final model.
    predictors: [spanned_angle, track_length, detection_area, cr_x_detections]
    # Elastic-net L1 weights tried by cross-validation (glmnet's alpha; 1 = lasso).
    alphas: [0.1, 0.5, 0.7, 0.9, 0.95, 0.99, 1.0]
    # Cross-validation folds, and the seed of their assignment (the same folds for every alpha).
    cv_folds: 10
    cv_seed: 0
    # Lambdas per path, from lambda_max down to lambda_min_ratio * lambda_max (log-spaced).
    lambda_count: 100
    lambda_min_ratio: 0.0001
    # Auto selection keeps scores above (density minimum - kde_std_factor * std of scores).
    kde_std_factor: 0.5
    # The density rule of the auto selection: "robust" counts a density peak only when its
    # basin holds selection_min_mode_share of the scored landmarks and its prominence is
    # selection_min_prominence of the highest peak, so that a few unusual landmarks cannot
    # move the threshold; "paper" counts every peak (Berrio et al., as published).
    selection_rule: robust
    # Robust rule: least share of the scored landmarks in a counted peak's basin, in [0, 1).
    selection_min_mode_share: 0.05
    # Robust rule: least prominence of a counted peak, as a fraction of the highest peak's
    # density, in [0, 1).
    selection_min_prominence: 0.1

    # ---- the selection's safety rails (applied after any rule; reported when they bind) ----
    # The auto selection never discards more than this fraction of the map's scored
    # landmarks; beyond it the best-ranked are kept (decision kept_cap). 1 = no cap.
    max_drop_fraction: 0.5
    # [landmarks] Coverage floor (after maplab's per-keyframe minimum): kept landmarks needed
    # within coverage_radius_m of every point of the stored sessions' trails; where a
    # selection leaves fewer, the best-ranked discarded ones are re-admitted (kept_coverage).
    coverage_min_landmarks: 3
    # [m] Radius of the coverage floor.
    coverage_radius_m: 30.0
    # [sessions] A landmark counts toward the floor only if it was matched in at least one of
    # the last this many sessions that exposed it (a parked car that left covers nothing).
    coverage_recent_sessions: 3
    # ---- persistence: is the landmark still there? (crates/map_scorer_core/src/persistence.rs) ----
    # Per session, the scans in which a landmark was within trajectory_radius_m of the
    # vehicle (while in the localiser's map) and how many matched it give the posterior
    # probability that it is still present (the persistence filter of Rosen et al., 2016).
    # a of the Beta prior over each landmark's own detection rate.
    detection_rate_prior_a: 1.0
    # b of that prior (a = b = 1: uniform, learnt from the landmark's own history).
    detection_rate_prior_b: 1.0
    # Probability per scan in reach that a landmark that has gone is matched anyway.
    false_match_rate: 0.01
    # [days] Half-life of the prior over when landmarks disappear.
    removal_half_life_days: 365.0
    # Correlation of a landmark's detections between the scans of one session (a parked car
    # hiding it for a whole pass, a forward camera passing it once): each session weighs as
    # n / (1 + (n - 1) * scan_correlation) independent scans, so one occluded pass is not
    # read as a removal. 0: the scans are independent.
    scan_correlation: 0.0
    # Below this probability a landmark is judged vanished: dropped in every prune mode
    # (DECISION_DROPPED_VANISHED), outside max_drop_fraction; only a keep pin overrides it.
    persistence_min: 0.5

    # ---- candidates: new landmarks, from the detections no landmark took ----
    # (Read from raw detections: association_source detections, or localiser with
    # detections_topic recorded. Candidates are folded from the sessions' stored sightings
    # when read, so these are not recorded in the state: a change refolds them. Candidate
    # ids lie in [2^52, 2^53), which no prior map may use.)

    # [m] A detection no landmark took joins the nearest candidate of its class within this,
    # else it founds one; a candidate's position is the mean of its detections.
    candidate_radius_m: 0.5
    # [sessions] A candidate is proposed (DECISION_PROPOSED) once detected in this many
    # sessions, ...
    candidate_min_sessions: 3
    # ... its persistence (the landmarks' model on its evidence) is at least this, ...
    candidate_min_persistence: 0.9
    # ... and its detection rate (frames that detected it over frames that had it in a
    # sensor footprint, since its first detection; or over its latest candidate_min_sessions
    # sessions when each of them detected it) is at least this.
    candidate_min_detection_rate: 0.3
    # What a proposed candidate becomes: propose (published on ~/candidate_map as
    # DECISION_PROPOSED; it joins the pruned map when prune_map's accept_ids names it) or add
    # (it joins the pruned map as DECISION_ADDED by itself). Run-time.
    candidate_policy: propose
