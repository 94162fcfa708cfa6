# Tiny preset: the tiny random VCICN on synthetic or small harvested shards, minutes on a 2-core CPU.
# NOT the paper's recipe (that is paper.yaml); values chosen so the loss visibly falls on a CPU.
resolution: 32                 # not from the paper (256): CPU-sized
train_batch_size: 2
max_train_steps: 300
learning_rate: 1.0e-3          # not from the paper (1e-4): a random-init tiny model needs more
lr_warmup_steps: 10
checkpointing_steps: 100
checkpoints_total_limit: 2
validation_steps: 100
validation_batches: 2
validation_inference_steps: 10
validation_guidance_scale: 3.0 # not from the paper
early_stopping_patience: 3
vae_pretrain_steps: 300        # ours: the tiny VAE starts random (SD/MVInpainter bring a trained one)
vae_learning_rate: 2.0e-3
