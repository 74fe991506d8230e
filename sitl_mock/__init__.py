"""sitl_mock: a simulated fleet of MAVLink vehicles. Uses pymavlink directly; never imports link or swarm_alloc."""
