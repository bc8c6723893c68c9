"""distnav_runtime: the navigator a robot carries — numpy and onnxruntime only.

Loads a bundle written by ``distnav export`` (a folder with ``manifest.json``, the ONNX graphs of the
encoder and the region heads, the selector, and for any-goal runs the region graph and the goal tables)
and steps it on camera frames::

    from distnav_runtime import Navigator
    nav = Navigator.load("navigator/", threads=1)
    nav.reset(goal=(41.6, 18.0, 90), start=(2.0, 3.2, 0))   # x, y metres, θ degrees (or a region name)
    action = nav.act(frame, odometry=odometry)                  # frame (H, W, 3) uint8; 0 forward, 1 left, 2 right

Importing it imports neither torch nor anything of the training stack.
"""

from distnav_runtime.errors import BundleError, ConfigError, DistnavError

__all__ = ["Navigator", "BundleError", "ConfigError", "DistnavError"]


def __getattr__(name):
    if name == "Navigator":  # onnxruntime is imported when the navigator is first asked for
        from distnav_runtime.navigator import Navigator

        return Navigator
    raise AttributeError(name)
