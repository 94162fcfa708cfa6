# Table III: r_v = 2.0 m.
nvsm:
  radius_m: 2.0
