"""link: the ground station's MAVLink layer (the only package that imports pymavlink on the station side)."""

__all__: list[str] = []
