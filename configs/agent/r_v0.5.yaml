# Table III: r_v = 0.5 m.
nvsm:
  radius_m: 0.5
