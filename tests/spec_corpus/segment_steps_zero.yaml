# expect: logging.segment_steps
# line: 4
logging:
  segment_steps: 0
