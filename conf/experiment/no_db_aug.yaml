# @package _global_
# DB-augmentation ablation: only the real training images are retrieved.
experiment_name: no_db_aug
retriever:
  db_augmentation: false
