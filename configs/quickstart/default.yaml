# The quickstart: every step small enough for a 2-core CPU in about 20 minutes.
train_homes: 3          # harvested for training (the paper: 145 HM3D training homes)
heldout_homes: 1        # validation + offline evaluation
harvest_preset: tiny    # configs/datagen/tiny.yaml
harvest_steps: 120      # exploration steps per home
view_size: 64           # NVSM / VCICN resolution (MVInpainter-O: 256)
train_steps: 150        # the paper: 10k steps at batch 64
eval_limit: 8           # held-out samples evaluated
episode_homes: 2
episodes_per_home: 2
navigate_limit: 4       # val_hard episodes navigated with the checkpoint
seed: 0
