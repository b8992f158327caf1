"""Hydra configs of lsgsfw, installed as the package ``lsgsfw_conf`` (pkg://lsgsfw_conf)."""
