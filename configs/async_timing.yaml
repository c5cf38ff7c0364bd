# Sensor timing of a simulated drive (fusionmot.sim.timing.TimingConfig): the default of
# `fusionmot sim-bag` and `fusionmot demo --async` for a scenario without a `timing:` section.
# Per sensor: capture rate [Hz], phase (first stamp) [s], and latency (arrival minus capture)
# [s], a normal distribution N(mean, std^2) truncated below at min, drawn per message (seeded).
# LiDAR and camera are not triggered together (13 ms apart at t = 0, then drifting through every
# phase since 10 and 15 Hz share a 5 Hz beat); a camera frame goes through a detector before it
# arrives, so it is later than the LiDAR scan and can overtake or be overtaken by it.
timing:
  lidar:
    rate: 10.0
    phase: 0.0
    latency: {mean: 0.05, std: 0.02, min: 0.01}
  camera:
    rate: 15.0
    phase: 0.013
    latency: {mean: 0.10, std: 0.03, min: 0.03}
  odometry:
    rate: 50.0
    phase: 0.0
    latency: {mean: 0.005, std: 0.002, min: 0.001}
