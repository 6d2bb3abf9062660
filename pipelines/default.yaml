# The default doorlog pipeline: the stages run in order; each declares its inputs and outputs.
# Per-stage parameters go under `params:` here, or in a --config file keyed by stage name.
name: default
stages:
  - name: ingest
