# A small, fast harvest for the quickstart and tests: shorter exploration, 64x64 views.
sim:
  max_steps: 120
  camera: {width: 160, height: 120}
agent:
  use_vcicn: false
  use_scs: false
  use_vcs: false
  nvsm:
    n_views: 8
    image_size: 64
  soim:
    f_O: 2
