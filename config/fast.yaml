# adf_vio speed preset: less front-end work per frame, for a CPU with no time to spare.
# Load with `adf-vio run SRC --config config/fast.yaml`, or as the node's `options_file`
# (a params file that sets these options, like config/ros.yaml, overrides it); every option
# not listed keeps its default (config/euroc.yaml).
#
# What it costs (docs/SPEED.md: 18 Dec, 30 synthetic runs, the three flights plain and hard,
# the standard and four other IMU draws, ukf, against the defaults on the same sequences):
# the RMS ATE's geometric mean 0.0137 m against 0.0128 m (+7 %); MH_01 worse on all ten runs;
# the geometric mean of the five paired ratios per flight: MH_01 +22 % plain, +25 % hard,
# V1_02 +16 % plain, -1.5 % hard, V2_01 +8 % plain, -21 % hard; no resets, no run over
# 0.03 m. The orientation NEES of plain V1_02 rises to 5.2-7.4 (2.1-3.0 with the defaults):
# the filter is over-confident there. What it buys: 1.15-1.20x the speed of the defaults
# from a bag in one process, 1.05-1.11x with --track-process (docs/SPEED.md).
frontend:
  # 120 tracks instead of 180: fewer LK points, stereo matches and track updates.
  max_features: 120
  # Pyramid levels of the temporal LK: 3 instead of 4 (half the motion per frame it reaches).
  lk_levels: 3
  # Stereo LK window: 15 px instead of 21 (about half the pixels per iteration).
  stereo_lk_window_px: 15
