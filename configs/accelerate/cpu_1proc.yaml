# One process on the CPU, every launch value stated; with the thread count, which accelerate's config file has no
# key for, `accelerate launch` prints no "values were not passed" warning:
#   accelerate launch --quiet --config_file configs/accelerate/cpu_1proc.yaml --num_cpu_threads_per_process 2 \
#     train/finetune.py --config tiny ...
compute_environment: LOCAL_MACHINE
distributed_type: "NO"
num_machines: 1
num_processes: 1
machine_rank: 0
mixed_precision: "no"
dynamo_config:
  dynamo_backend: "NO"
main_training_function: main
use_cpu: true
