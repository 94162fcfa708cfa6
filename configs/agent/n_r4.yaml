# Table III: N_R = 4 views.
nvsm:
  n_views: 4
