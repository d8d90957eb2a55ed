# pantry report sweep=runs/paper out=runs/paper/report
defaults:
  - report_schema
  - hydra: pantry
  - _self_

sweep: runs/paper
out: ${sweep}/report
