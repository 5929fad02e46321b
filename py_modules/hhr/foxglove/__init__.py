"""Foxglove for hhr: ``hhr log export`` (a bus log as MCAP) and ``hhr-foxglove`` (the live bus over the
Foxglove WebSocket protocol), both through one converter (``convert``) and JSON Schemas generated from
``lcmtypes/*.lcm`` (``lcmschema``). See README.md."""
