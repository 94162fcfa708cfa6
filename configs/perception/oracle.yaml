# Oracle perception, a diagnostic (`AGENT@oracle`): SOIM reads the simulator's ground truth. Never a result.
backends:
  detector: oracle
  segmenter: oracle
