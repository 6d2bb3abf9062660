# Only read the log: its summary and the RGB-D frames table.
name: ingest
stages:
  - name: ingest
