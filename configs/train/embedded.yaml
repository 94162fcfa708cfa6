# The recipe of the shipped VCICN (splatsearch/models/vcicn_embedded, its MODEL_CARD.md): the tiny model
# trained from scratch on the embedded homes' harvest at 128 px (the bench's NVSM size), on a 2-core CPU.
# NOT the paper's recipe (paper.yaml: MVInpainter-O at 256 px, 10k steps, batch 64, lr 1e-4): no weights
# can be downloaded here, so the model, its VAE included, starts random. Values are ours, chosen for a
# run of under half an hour on this CPU (docs/history/vcicn.md says what was tried).
resolution: 128                # the bench's NVSM views (agent nvsm.image_size=128)
train_batch_size: 2
max_train_steps: 1200         # the validation loss had flattened (0.1303 at 1000, 0.1294 at 1200)
learning_rate: 1.0e-3          # a random-init tiny model needs more than the paper's 1e-4
lr_warmup_steps: 100
checkpointing_steps: 200
checkpoints_total_limit: 2
validation_steps: 200
validation_inference_steps: 10
validation_guidance_scale: 1.0 # the agent's (splatsearch/agent.py VCICNRunConfig)
vae_pretrain_steps: 400        # the tiny VAE starts random (SD/MVInpainter bring a trained one)
vae_learning_rate: 2.0e-3
