"""torquelimits: pose- and velocity-dependent joint torque limits from motion capture.

For users of a published package: ``torquelimits.load(path)`` (numpy, pyarrow and onnxruntime
only; imported on first use so that ``import torquelimits`` stays light).
"""

__all__ = ["load"]


def __getattr__(name: str):
    if name in ("load", "TorqueLimits", "JointGrid", "LimitsError"):
        from torquelimits.package import load as consumer

        return getattr(consumer, name)
    raise AttributeError(f"module 'torquelimits' has no attribute {name!r}")
