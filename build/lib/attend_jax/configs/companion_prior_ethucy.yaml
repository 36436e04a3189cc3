# Companion-position prior distrib(x, y) of eq. (5): Gaussian lobes in the target's body frame
# (x forward, y left; metres).  Written by scripts/fit_companion_prior.py.
lobes:
- mu_x: 0.0
  mu_y: 0.7147437930107117
  sigma_x: 0.35328754782676697
  sigma_y: 0.22352145612239838
  weight: 1.0
- mu_x: 0.0
  mu_y: -0.7147437930107117
  sigma_x: 0.35328754782676697
  sigma_y: 0.22352145612239838
  weight: 1.0
fit:
  data: ../shared/data/eth_ucy
  min_speed_mps: 0.3
  max_dist_m: 2.0
  offsets: 8992
  offsets_used: 8956
  offsets_per_scene:
    seq_eth: 1880
    seq_hotel: 1528
    zara01: 2204
    zara02: 3380
