# The paper's urban validation scene (Sec. III-B, Table II): the ego drives along a city street,
# slows down and turns left at an intersection, then accelerates along the cross street.
# Agents: 3 cars, 1 cyclist, 3 pedestrians; static clutter: parked cars, building walls, poles,
# trees; occlusions by parked cars and by the agents themselves.
#
# Map frame: x east, y north [m]. Our street runs along x (ego lane y = 0, oncoming lane
# y = 3.5, parking lane y = -2.75, sidewalks y < -3.75 and y > 5.25). The cross street runs
# along y (north-bound lane x = 85, south-bound lane x = 81.5, bike lane x = 87.5).
scenario:
  name: urban
  duration: 20.0
  rate: 10.0
  seed: 0
  ego:
    start: [0.0, 0.0]
    heading_deg: 0.0
    profile:
      - {t: 0.0, v: 8.0}
      - {t: 4.0, v: 9.0}
      - {t: 6.0, v: 9.0}
      - {t: 8.55, v: 4.75, omega_deg: 0.0}
      - {t: 9.0, v: 4.0, omega_deg: 8.1}
      - {t: 9.55, v: 4.0, omega_deg: 18.0}
      - {t: 13.55, v: 4.0, omega_deg: 18.0}
      - {t: 14.55, v: 4.0, omega_deg: 0.0}
      - {t: 15.0, v: 4.0}
      - {t: 19.0, v: 8.0}
  agents:
    # lead car in the ego lane: speeds up, crosses the intersection ahead of the cyclist,
    # slows down and speeds up again while the ego turns away
    - name: car_1
      kind: car
      model: bicycle
      start: [16.0, 0.0]
      heading_deg: 0.0
      dims: [4.4, 1.8, 1.5]
      profile:
        - {t: 0.0, v: 8.0}
        - {t: 3.0, v: 10.0}
        - {t: 9.0, v: 10.0}
        - {t: 11.0, v: 7.0}
        - {t: 14.0, v: 11.0}
    # waits at the stop line of the cross street (in view from the start), pulls away north
    # with a small weave; the ego follows it after its turn
    - name: car_2
      kind: car
      model: bicycle
      start: [85.0, 12.0]
      heading_deg: 90.0
      dims: [4.7, 1.85, 1.45]
      profile:
        - {t: 0.0, v: 0.0}
        - {t: 5.0, v: 0.0}
        - {t: 10.0, v: 6.0}
        - {t: 16.0, v: 7.0, steer_deg: 0.0}
        - {t: 16.6, v: 7.0, steer_deg: -2.0}
        - {t: 17.2, v: 7.0, steer_deg: 0.0}
        - {t: 17.8, v: 7.0, steer_deg: 2.0}
        - {t: 18.4, v: 7.0, steer_deg: 0.0}
    # oncoming car that brakes, turns right into the cross street's left lane and speeds up
    - name: car_3
      kind: car
      model: bicycle
      start: [108.0, 3.5]
      heading_deg: 180.0
      dims: [4.2, 1.75, 1.55]
      profile:
        - {t: 0.0, v: 6.0}
        - {t: 1.5, v: 4.0}
        - {t: 3.75, v: 4.0, steer_deg: 0.0}
        - {t: 4.25, v: 4.0, steer_deg: -17.0}
        - {t: 7.22, v: 4.0, steer_deg: -17.0}
        - {t: 7.72, v: 4.0, steer_deg: 0.0}
        - {t: 10.25, v: 7.0}
    # cyclist riding north in the cross street's bike lane, crossing in front of the ego
    - name: cyclist_1
      kind: cyclist
      model: bicycle
      wheelbase: 1.1
      start: [87.5, -48.0]
      heading_deg: 90.0
      profile:
        - {t: 0.0, v: 4.5}
        - {t: 6.0, v: 5.5}
        - {t: 12.0, v: 4.0}
        - {t: 16.0, v: 5.0}
    # pedestrian on the far corner: walks west, stops at the kerb, then turns left (south)
    # on a walking arc (25 deg/s, radius ~2.5 m) onto the cross street's east sidewalk
    - name: pedestrian_1
      kind: pedestrian
      start: [98.0, -5.0]
      heading_deg: 180.0
      profile:
        - {t: 0.0, v: 1.4}
        - {t: 3.0, v: 1.4}
        - {t: 4.0, v: 0.0}
        - {t: 6.0, v: 0.0, omega_deg: 0.0}
        - {t: 7.5, v: 1.0, omega_deg: 25.0}
        - {t: 9.6, v: 1.2, omega_deg: 25.0}
        - {t: 11.1, v: 1.3, omega_deg: 0.0}
    # pedestrian walking south on the cross street's west sidewalk, waiting, then turning
    # towards the road (20 deg/s) and stopping at the kerb
    - name: pedestrian_2
      kind: pedestrian
      start: [78.0, 58.0]
      heading_deg: -90.0
      profile:
        - {t: 0.0, v: 1.2}
        - {t: 9.0, v: 1.2}
        - {t: 10.0, v: 0.0, omega_deg: 0.0}
        - {t: 12.0, v: 0.0, omega_deg: 0.0}
        - {t: 13.5, v: 0.5, omega_deg: 20.0}
        - {t: 16.5, v: 0.4, omega_deg: 20.0}
        - {t: 18.0, v: 0.0, omega_deg: 0.0}
    # pedestrian strolling along the left sidewalk of our street, weaving, slowing down
    - name: pedestrian_3
      kind: pedestrian
      start: [48.0, 6.5]
      heading_deg: 0.0
      profile:
        - {t: 0.0, v: 1.0, omega_deg: 0.0}
        - {t: 2.0, v: 1.0, omega_deg: 12.0}
        - {t: 4.0, v: 1.1, omega_deg: -12.0}
        - {t: 6.0, v: 1.1, omega_deg: 0.0}
        - {t: 8.0, v: 0.3}
        - {t: 10.0, v: 1.2}
  clutter:
    # building fronts along our street (gap for the intersection at 75 < x < 95)
    - {kind: building, position: [35.0, -16.0], dims: [70.0, 16.0, 12.0]}
    - {kind: building, position: [35.0, 18.0], dims: [70.0, 16.0, 15.0]}
    - {kind: building, position: [125.0, -16.0], dims: [50.0, 16.0, 10.0]}
    - {kind: building, position: [125.0, 18.0], dims: [50.0, 16.0, 12.0]}
    # along the cross street
    - {kind: building, position: [66.0, 60.0], dims: [18.0, 80.0, 14.0]}
    - {kind: building, position: [104.0, 60.0], dims: [18.0, 80.0, 12.0]}
    - {kind: wall, position: [60.0, -7.8], heading_deg: 0.0, dims: [20.0, 0.3, 1.2]}
    - {kind: wall, position: [93.5, 30.0], heading_deg: 90.0, dims: [16.0, 0.3, 1.0]}
  rows:
    - {kind: car, start: [4.0, -2.75], end: [62.0, -2.75], spacing: 6.5, jitter: 0.3, fill: 0.6}
    - {kind: car, start: [100.0, -2.75], end: [140.0, -2.75], spacing: 6.5, jitter: 0.3, fill: 0.5}
    - {kind: pole, start: [2.0, -4.1], end: [72.0, -4.1], spacing: 18.0, jitter: 0.5}
    - {kind: pole, start: [5.0, 5.6], end: [72.0, 5.6], spacing: 20.0, jitter: 0.5}
    - {kind: pole, start: [89.6, 14.0], end: [89.6, 80.0], spacing: 17.0, jitter: 0.5}
    - {kind: vegetation, start: [8.0, -6.0], end: [70.0, -6.0], spacing: 14.0, jitter: 0.8,
       fill: 0.8, dims: [2.6, 2.6, 3.0]}
    - {kind: vegetation, start: [100.0, -6.0], end: [140.0, -6.0], spacing: 14.0, jitter: 0.8,
       fill: 0.8, dims: [2.6, 2.6, 3.0]}
    - {kind: vegetation, start: [76.0, 20.0], end: [76.0, 80.0], spacing: 12.0, jitter: 0.5,
       fill: 0.7, dims: [2.0, 2.0, 2.8]}

# Sensors and scoring of `fusionmot demo` (fusionmot.apps.demo.DemoConfig).
demo:
  lidar_sensor: RS-M1x2      # the paper's two Robosense M1 (180 deg, 0.2 deg)
  camera: zed2i              # the paper's 120-deg camera, for the detection-noise model
  cnn_camera: kitti_p2       # the shipped CNN is trained at KITTI P2 geometry
  # The single CNN pass: the flip test's gain in the tracker was within the seed-to-seed noise,
  # at about 1.7 times the inference time (docs/decisions.md#cnn_flip_test).
  cnn_flip_test: false
  # Without the depth refiner (DetectorConfig.refine_depth): it tracks the cars more closely,
  # but its depths pair a far pedestrian with its cluster where the CNN often calls it a
  # cyclist, and the fused tracker does worse (docs/decisions.md#cnn_refine_depth).
  cnn_refine_depth: false
  # Calibration of the CNN's own per-detection uncertainty, per class: (position, heading)
  # factors on its standard deviations, from `python benchmarks/cnn_sigma_calibration.py` on
  # noise seed 1 (not the default seed 0) for the shipped weights: moment matching times the
  # AR(1) inflation for the errors' frame-to-frame correlation, as for the noise model below
  # (docs/decisions.md#cnn_sigma_scale).
  cnn_sigma_scale:
    car: [3.11, 2.83]
    pedestrian: [0.91, 1.24]
    cyclist: [2.05, 2.07]
  match_gate: 2.0            # track-truth matching gate [m]
  min_lidar_points: 10       # visible: >= 10 LiDAR returns ...
  min_camera_visible: 0.3    # ... or >= 30 % of the object unoccluded in the image
  max_range: {car: 50.0, pedestrian: 40.0, cyclist: 40.0}   # ... and within the nuScenes
                                                           # evaluation radius of its class

# Tracker overrides for the simulated sensors (everything else: fusionmot.tracking defaults).
tracker:
  # The LiDAR units sit 1 m ahead of the ego origin: exact viewing direction for the
  # visible-surface correction of LiDAR centroids.
  lidar_origin: [1.0, 0.0]
  # -2 ln of the CNN's pedestrian/cyclist confusion odds, added to the cost of a detection of
  # another class, so an object's own-class detection wins a contest in the gate
  # (docs/decisions.md#class_mismatch_cost).
  class_mismatch_cost: 7.0
  per_class:
    # Camera noise: the detection-noise model's sigmas (fusionmot.sim.camera defaults) times
    # sqrt((1 + rho) / (1 - rho)), the variance inflation that makes an AR(1)-correlated error
    # with coefficient rho behave like white noise in the filter (rho = 0.7 cars/cyclists ->
    # x2.38, 0.6 pedestrians -> x2.0). Simulated cars are exact boxes, so the shape-model error
    # of the LiDAR surface correction is small (5 % instead of 15 %). Confirmation after 3 hits
    # of 3 frames lets the speed (born at 0) converge before a track is reported. The CNN's far
    # detections are metres off in depth and pair with whatever cluster lies on their ray: a
    # birth needs a cluster over 0.3 of the detection's min(l, w). A far CNN detection can be
    # 10-30 m deep in its own covariance: a camera-track pair more than 5 m apart is refused
    # whatever its Mahalanobis distance. With that, the cars' seen faces can also give their
    # heading (lidar_axis_sigma). What each setting gained: docs/decisions.md (the headings
    # birth_min_extent, camera_max_distance, lidar_axis_sigma, heading_vote_max_std) and
    # docs/results.md#replay-over-many-seeds.
    car:
      confirm_hits: 3
      confirm_window: 3
      birth_min_extent: 0.3
      camera_max_distance: 5.0
      lidar_axis_sigma: 0.02   # the seen faces' axis as a heading measurement (floor 1.1 deg)
      lidar_surface_sigma: 0.05
      camera_sigma_depth: [0.24, 0.06]
      camera_sigma_lateral: [0.12, 0.0095]
      camera_sigma_psi: 0.17
    cyclist:
      confirm_hits: 3
      confirm_window: 3
      # The CNN labels a far pedestrian a cyclist now and then, mostly weakly; such a track gets
      # a cyclist's 1.8 m box, and the LiDAR surface correction puts it up to 0.9 m behind the
      # pedestrian's points. So a cyclist birth (and a vote for the class) needs a score of 0.7
      # (docs/decisions.md#birth_min_score).
      birth_min_score: 0.7
      birth_min_extent: 0.3
      camera_max_distance: 5.0
      lidar_surface_sigma: 0.05
      camera_sigma_depth: [0.24, 0.071]
      camera_sigma_lateral: [0.12, 0.0095]
      camera_sigma_psi: 0.33
    pedestrian:
      confirm_hits: 3
      confirm_window: 3
      birth_min_extent: 0.3
      camera_max_distance: 5.0
      sigma_yaw_accel: 1.0     # pedestrians here turn at <= 25 deg/s on walking arcs
      camera_sigma_depth: [0.16, 0.06]
      camera_sigma_lateral: [0.08, 0.008]
      camera_sigma_psi: 0.42
