"""The model format: what the generator's streams are and how a model folder describes them.

Torch-free and small, so that the runtime (`dyadbot.generator`), evaluation and training
all read one source of truth:

- `parts`: the motion streams (speaker/listener × body/hands/face), their columns in the
  SMPL-X layout, their 6D features, and the chain transformer's token order;
- `rotation6d`: axis-angle ⇄ 6D rotation features (numpy);
- `manifest`: manifest.json of a model folder (`dyadbot export` writes it, every command
  that runs a model reads it).
"""
