# The quickstart: every step small enough for a 2-core CPU in about 5 minutes (3.4 to 6.3 min measured, installs not included).
train_homes: 3          # harvested for training (the paper: 145 HM3D training homes)
heldout_homes: 1        # validation + offline evaluation
harvest_preset: tiny    # configs/datagen/tiny.yaml
harvest_steps: 120      # exploration steps per home
view_size: 64           # NVSM / VCICN resolution (MVInpainter-O: 256)
train_steps: 300        # the paper: 10k steps at batch 64
vae_pretrain_steps: 300 # ours: the tiny VAE starts random (train/vae.py)
eval_limit: 8           # held-out samples evaluated
episode_homes: 2
episodes_per_home: 2
navigate_limit: 3       # val_hard episodes navigated with the checkpoint
navigate_camera: [160, 120]  # robot camera while navigating (default 320x240)
navigate_steps: 500     # step budget per episode (the default; at 250 every episode ran out of steps)
seed: 0
