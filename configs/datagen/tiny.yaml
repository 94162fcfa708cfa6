# A small, fast harvest for the quickstart and tests: shorter exploration, 64x64 views.
sim:
  max_steps: 120
  camera: {width: 160, height: 120}
agent:
  nvsm:
    image_size: 64
  soim:
    f_O: 2
