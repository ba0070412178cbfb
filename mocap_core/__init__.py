"""Low-cost motion capture core: BVH, simulated Wii sensors, the manifold model and synthesis.

Pure Python (numpy, scipy, scikit-learn); never imports ``bpy``. See ``docs/architecture.md``.
"""

__version__ = "0.1.0"
