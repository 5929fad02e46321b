"""Bridges between the LCM bus and robot hardware (serial firmware link, ...)."""
