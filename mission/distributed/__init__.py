"""Agents behind a transport (DESIGN.md): schemas, transports, network model, consensus brains.

Mission floor: never imports mujoco or sim. See docs/distributed.md.
"""
