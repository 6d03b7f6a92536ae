# Benchmark variant: the learned matcher (orienternet.yaml) on ground-truth BEV masks instead of the
# cameras, the learned counterpart of the non-learned search on perfect BEV (template_oracle.yaml) and
# of holo_oracle.yaml.
defaults: [orienternet.yaml]
model:
  bev_input: oracle
