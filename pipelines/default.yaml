# The default doorlog pipeline (doorlog run): stages in order; each declares its inputs and outputs
# (see doorlog/pipeline/stages.py). Per-stage parameters go under `params:` here, or in a
# --config YAML keyed by stage name, e.g.  detect: {stride: 2}  or  grasp: {boxes: truth} (an
# ablation: the simulator's ground-truth boxes instead of the detector's).
name: default
stages:
  - name: ingest
  - name: detect
    params: {stride: 1, conf: 0.25}
  - name: grasp
    params: {boxes: detections}
  - name: unlatch
  - name: trajectories
  - name: articulation
  - name: replan
  - name: report
  - name: view
    params: {every: 1}
