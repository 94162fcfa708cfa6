"""VCICN training: the accelerate entry point ``train/finetune.py`` and its helpers."""
