"""Built-in procedural UAV benchmark (synthetic_uav dataset)."""
