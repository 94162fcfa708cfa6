# Oracle perception, a diagnostic layered on configs/perception/default.yaml by `AGENT@oracle` (e.g.
# navigate bench --agents splatsearch@oracle): SOIM's detector and segmenter read the simulator's ground truth
# (the instance and class images of what is visible), in the frames and in the goal image. Never a result:
# the default agent sees pixels only.
backends:
  detector: oracle
  segmenter: oracle
