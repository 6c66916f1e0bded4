"""Actuator drivers: the interface (`base.ActuatorDriver`), its discovery, and the shipped drivers."""
