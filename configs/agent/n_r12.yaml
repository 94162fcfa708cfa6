# Table III: N_R = 12 views.
nvsm:
  n_views: 12
