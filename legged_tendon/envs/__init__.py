"""Newton environments and their configs; tasks are looked up through ``registry``."""
