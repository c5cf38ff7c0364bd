# A road that climbs: flat, then a 6 % grade from x = 20 m and 10 % from x = 90 m, with a 2 %
# cross slope (camber). The ego drives straight up the hill, so the ground ahead rises in the
# ego frame: a flat-ground assumption in LiDAR ground removal fails here.
scenario:
  name: slope
  duration: 15.0
  rate: 10.0
  seed: 0
  ground:
    breaks: [20.0, 90.0]
    grades: [0.0, 0.06, 0.10]
    cross_slope: 0.02
  ego:
    start: [0.0, 0.0]
    heading_deg: 0.0
    profile:
      - {t: 0.0, v: 7.0}
      - {t: 6.0, v: 9.0}
      - {t: 10.0, v: 6.0}
  agents:
    - name: car_1
      kind: car
      model: bicycle
      start: [18.0, 0.0]
      heading_deg: 0.0
      profile:
        - {t: 0.0, v: 7.0}
        - {t: 5.0, v: 8.0}
        - {t: 9.0, v: 5.0}
    - name: car_2
      kind: car
      model: bicycle
      start: [140.0, 3.5]
      heading_deg: 180.0
      profile:
        - {t: 0.0, v: 8.0}
        - {t: 8.0, v: 10.0}
    - name: cyclist_1
      kind: cyclist
      model: bicycle
      wheelbase: 1.1
      start: [30.0, -2.5]
      heading_deg: 0.0
      profile:
        - {t: 0.0, v: 5.0}
        - {t: 8.0, v: 4.0}
    - name: pedestrian_1
      kind: pedestrian
      start: [45.0, -5.0]
      heading_deg: 180.0
      profile:
        - {t: 0.0, v: 1.3}
        - {t: 5.0, v: 1.3, omega_deg: 0.0}
        - {t: 5.5, v: 0.8, omega_deg: 60.0}
        - {t: 7.0, v: 0.8, omega_deg: 60.0}
        - {t: 7.5, v: 1.3, omega_deg: 0.0}
  rows:
    - {kind: pole, start: [5.0, -4.5], end: [150.0, -4.5], spacing: 20.0, jitter: 0.5}
    - {kind: wall, start: [0.0, 8.0], end: [150.0, 8.0], spacing: 12.0, dims: [11.5, 0.3, 2.0]}
    - {kind: vegetation, start: [10.0, -7.5], end: [150.0, -7.5], spacing: 15.0, jitter: 1.0,
       fill: 0.7}
    - {kind: car, start: [60.0, 5.5], end: [120.0, 5.5], spacing: 7.0, jitter: 0.3, fill: 0.5}
