"""The AR view: hhr-viewer bridges LCM to a Three.js page over a WebSocket (see README.md)."""
from hhr.viewer.encode import DEFAULT_CHANNELS, PROTOCOL_VERSION, decode_paint_frame
from hhr.viewer.scene import SceneError, example_scene, heatmap_density

__all__ = ["DEFAULT_CHANNELS", "PROTOCOL_VERSION", "decode_paint_frame", "SceneError", "example_scene",
           "heatmap_density"]
